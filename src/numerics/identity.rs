//! When two configurations are the same state (paper eqn 7, model.md section 3). One rule for
//! minima and saddles.

use crate::model::HertzDisks;

/// Which comparison to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IdentityRule {
    /// model.md's rule: the same when every disk that is a non-rattler in either configuration
    /// moved less than `sqrt(tol)`: `max_i (dx_i^2 + dy_i^2) < tol`. When neither has a
    /// non-rattler, all disks are compared.
    #[default]
    MaxDisplacement,
    /// The published reference code's rule: over the new configuration's non-rattlers, the sum
    /// of squared displacements is below `tol`; a new configuration without non-rattlers is
    /// always new.
    Reference,
}

/// What [`IdentityRule::MaxDisplacement`] compares when neither configuration has a
/// non-rattler.
///
/// At a saddle a contact is breaking, so a disk often has only 2 contacts; the recursive rattler
/// rule removes it, its neighbours fall below 3, and the removal runs through the whole packing
/// (18% of the paper job's stored saddles have all 19 disks as rattlers). Such a saddle still has
/// a force network: only the disks that touch nothing are free. Compared on all disks, two
/// strings that reach the same saddle with a free disk in another place give two saddles with
/// energies equal to 12 digits or more and the same edge (the README's *Identity* paragraph has a
/// query that finds them in a store).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Floppy {
    /// model.md's rule: all disks.
    #[default]
    AllDisks,
    /// The disks that press on another disk or a wall with a force above [`BEARING_FORCE`] in
    /// either configuration, and any disk with a non-finite coordinate (all disks when none
    /// presses): a free disk's place does not make another saddle. Like the rest of the rule it
    /// applies to every comparison of the run: saddles, minima, the near side of a descent and
    /// the refined saddle against its climbing image.
    Contacts,
}

/// The contact force below which [`Floppy::Contacts`] takes a disk as free: 10 times the
/// largest force left at refined states (1e-12). Free disks that end a descent or a refinement
/// just grazing a neighbour or a wall press with forces of 1e-13 and below; at the paper job's
/// saddles every other contact presses with 1e-9 or more.
pub const BEARING_FORCE: f64 = 1e-11;

/// The identity rule with its tolerance (1e-4 in the paper).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Identity {
    pub rule: IdentityRule,
    pub tol: f64,
    /// Absent from stores made before it existed, which resume with model.md's rule.
    #[serde(default)]
    pub floppy: Floppy,
}

impl Default for Identity {
    fn default() -> Self {
        Self {
            rule: IdentityRule::MaxDisplacement,
            tol: 1e-4,
            floppy: Floppy::AllDisks,
        }
    }
}

fn disp2(a: &[f64], b: &[f64], i: usize) -> f64 {
    let dx = a[2 * i] - b[2 * i];
    let dy = a[2 * i + 1] - b[2 * i + 1];
    dx * dx + dy * dy
}

/// Whether disk `i` moved by less than `sqrt(tol)` (false for a non-finite coordinate).
fn stayed(a: &[f64], b: &[f64], i: usize, tol: f64) -> bool {
    disp2(a, b, i) < tol
}

fn finite(x: &[f64], i: usize) -> bool {
    x[2 * i].is_finite() && x[2 * i + 1].is_finite()
}

/// [`Floppy::Contacts`]: the disks compared are those pressing in `a` or `b` and those with a
/// non-finite coordinate (which fails every overlap test; compared, it is never the same), or all
/// disks when none presses. Decided from the disks that moved by `sqrt(tol)` or more (a
/// non-finite one among them): the same when none did; otherwise the same only when all of them
/// are finite and free in both and some other disk presses. So two different states cost a scan
/// of the first moved disk's pairs, not a pair search of both (the runner compares each new
/// state with every known one).
fn same_pressed(disks: &HertzDisks, a: &[f64], b: &[f64], tol: f64) -> bool {
    let mut moved = (0..a.len() / 2).filter(|&i| !stayed(a, b, i, tol)).peekable();
    if moved.peek().is_none() {
        return true;
    }
    let free = |i: usize| {
        finite(a, i)
            && finite(b, i)
            && !disks.presses(a, i, BEARING_FORCE)
            && !disks.presses(b, i, BEARING_FORCE)
    };
    moved.all(free)
        && (disks.bearing(a, BEARING_FORCE).contains(&true)
            || disks.bearing(b, BEARING_FORCE).contains(&true))
}

impl Identity {
    /// Whether the `new` configuration (with its rattler mask) is the same state as the `known`
    /// one, both of `disks`. The reference rule is not symmetric, hence the names.
    pub fn same(
        &self,
        disks: &HertzDisks,
        new: &[f64],
        new_rattlers: &[bool],
        known: &[f64],
        known_rattlers: &[bool],
    ) -> bool {
        let n = new.len() / 2;
        match self.rule {
            IdentityRule::MaxDisplacement => {
                if (0..n).any(|i| !new_rattlers[i] || !known_rattlers[i]) {
                    return (0..n)
                        .filter(|&i| !new_rattlers[i] || !known_rattlers[i])
                        .all(|i| stayed(new, known, i, self.tol));
                }
                match self.floppy {
                    Floppy::AllDisks => (0..n).all(|i| stayed(new, known, i, self.tol)),
                    Floppy::Contacts => same_pressed(disks, new, known, self.tol),
                }
            }
            IdentityRule::Reference => {
                if new_rattlers.iter().all(|&r| r) {
                    return false;
                }
                let sum: f64 = (0..n)
                    .filter(|&i| !new_rattlers[i])
                    .map(|i| disp2(new, known, i))
                    .sum();
                sum < self.tol
            }
        }
    }

    /// The largest squared displacement of a compared disk (for reports).
    pub fn max_displacement2(new: &[f64], known: &[f64]) -> f64 {
        (0..new.len() / 2)
            .map(|i| disp2(new, known, i))
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numerics::jamming;

    /// Three disks of radius 0.1 in the unit box: 0 and 1 press on each other (overlap 0.01),
    /// 2 touches nothing. Each has fewer than 3 contacts, so all three are rattlers.
    fn system() -> (HertzDisks, Vec<f64>) {
        let disks = HertzDisks::new(vec![0.1; 3], 1.0, 1.0, 1.0).unwrap();
        (disks, vec![0.3, 0.5, 0.49, 0.5, 0.8, 0.8])
    }

    fn same(rule: Identity, disks: &HertzDisks, a: &[f64], b: &[f64]) -> bool {
        let (ra, _) = jamming::rattlers(disks, a);
        let (rb, _) = jamming::rattlers(disks, b);
        assert!(ra.iter().chain(&rb).all(|&r| r), "the cases are floppy");
        rule.same(disks, a, &ra, b, &rb)
    }

    fn with(floppy: Floppy) -> Identity {
        Identity {
            floppy,
            ..Identity::default()
        }
    }

    /// `x` with coordinate `k` set to `v`.
    fn set(x: &[f64], k: usize, v: f64) -> Vec<f64> {
        let mut y = x.to_vec();
        y[k] = v;
        y
    }

    /// Under both choices: `a` is itself, and `b` is another state.
    fn apart_under_both(disks: &HertzDisks, a: &[f64], b: &[f64]) {
        for floppy in [Floppy::AllDisks, Floppy::Contacts] {
            assert!(!same(with(floppy), disks, a, b), "{floppy:?}");
            assert!(same(with(floppy), disks, a, a), "{floppy:?}");
        }
    }

    #[test]
    fn floppy_configurations_compare_all_disks_or_the_pressed_ones() {
        let (disks, a) = system();
        let free_moved = set(&a, 5, 0.6);
        assert!(!same(with(Floppy::AllDisks), &disks, &a, &free_moved));
        assert!(same(with(Floppy::Contacts), &disks, &a, &free_moved));
        // A pressed disk that moves by 0.02 (still pressing) makes another state under both.
        apart_under_both(&disks, &a, &set(&a, 1, 0.52));
    }

    #[test]
    fn a_disk_that_only_grazes_is_free_and_one_that_presses_is_not() {
        let (disks, a) = system();
        // Disk 2 against the left wall with w = 1e-13 (force 1e-13), then w = 1e-10.
        let at_wall = |w: f64| set(&a, 4, 0.1 - w);
        assert_eq!(disks.bearing(&at_wall(1e-13), BEARING_FORCE), [true, true, false]);
        assert_eq!(disks.bearing(&at_wall(1e-10), BEARING_FORCE), [true, true, true]);
        let contacts = with(Floppy::Contacts);
        assert!(same(contacts, &disks, &a, &at_wall(1e-13)));
        assert!(!same(contacts, &disks, &a, &at_wall(1e-10)));
        assert!(
            !same(contacts, &disks, &at_wall(1e-10), &a),
            "pressed in `new` only"
        );
        // A pair's force is kappa delta^(5/4): delta = 1e-8 presses with 1e-10, 1e-10 with 3e-13.
        let pair = |delta: f64| vec![0.3, 0.5, 0.5 - delta, 0.5, 0.8, 0.8];
        assert_eq!(disks.bearing(&pair(1e-8), BEARING_FORCE), [true, true, false]);
        assert_eq!(disks.bearing(&pair(1e-10), BEARING_FORCE), [false; 3]);
    }

    #[test]
    fn without_a_pressed_disk_all_disks_are_compared() {
        let (disks, _) = system();
        let apart = vec![0.2, 0.2, 0.5, 0.5, 0.8, 0.8];
        apart_under_both(&disks, &apart, &set(&apart, 5, 0.7));
    }

    #[test]
    fn a_free_disk_with_a_non_finite_coordinate_is_never_the_same() {
        let (disks, a) = system();
        let b = set(&a, 4, f64::NAN);
        let all = vec![true; 3];
        assert!(!with(Floppy::Contacts).same(&disks, &a, &all, &b, &all));
        assert!(!with(Floppy::Contacts).same(&disks, &b, &all, &a, &all));
    }

    #[test]
    fn the_floppy_choice_leaves_other_comparisons_alone() {
        let (disks, a) = system();
        // The pressed disk 1 moves by 0.05: with disk 0 a non-rattler in one of them, only disk
        // 0 is compared, whatever the choice; without, the pressed disk 1 is.
        let b = set(&a, 3, 0.55);
        let (mut ra, rb) = (vec![true; 3], vec![true; 3]);
        ra[0] = false;
        for floppy in [Floppy::AllDisks, Floppy::Contacts] {
            assert!(with(floppy).same(&disks, &a, &ra, &b, &rb), "{floppy:?}");
            assert!(!with(floppy).same(&disks, &a, &rb, &b, &rb), "{floppy:?}");
        }
        // The reference rule: a configuration without non-rattlers is always new.
        let reference = Identity {
            rule: IdentityRule::Reference,
            ..Identity::default()
        };
        assert!(!reference.same(&disks, &a, &rb, &a, &rb));
    }

    /// [`Floppy::Contacts`] as its doc states it: compare the disks pressing in either state and
    /// the non-finite ones, or all disks when none presses.
    fn same_by_definition(disks: &HertzDisks, a: &[f64], b: &[f64], tol: f64) -> bool {
        let (pa, pb) = (disks.bearing(a, BEARING_FORCE), disks.bearing(b, BEARING_FORCE));
        let none = !pa.iter().chain(&pb).any(|&p| p);
        (0..a.len() / 2)
            .filter(|&i| none || pa[i] || pb[i] || !finite(a, i) || !finite(b, i))
            .all(|i| stayed(a, b, i, tol))
    }

    /// The shortcut from the moved disks decides as the definition does, on random pairs of
    /// states (each disk kept, nudged below `sqrt(tol)`, moved, or NaN) of the paper's disks in
    /// the box, the paper's disks over 1.5 times the box, and 19 disks of radius 0.02 (often
    /// touching nothing). Each way the decision can go is taken many times, the shortcut's last
    /// test included.
    #[test]
    fn contacts_decide_as_their_definition_on_random_pairs() {
        use rand::{Rng, SeedableRng};
        let paper = HertzDisks::paper();
        let small = HertzDisks::new(vec![0.02; 19], 1.0, 1.0, 1.0).unwrap();
        let rule = with(Floppy::Contacts);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        // [same, apart because a moved disk presses or is NaN, apart because nothing presses,
        // same although a free disk moved]
        let mut seen = [0; 4];
        for case in 0..30_000 {
            let (disks, spread) = match case % 3 {
                0 => (&paper, 1.0),
                1 => (&paper, 1.5),
                _ => (&small, 1.0),
            };
            let a: Vec<f64> = (0..38).map(|_| spread * rng.gen::<f64>()).collect();
            let mut b = a.clone();
            for i in 0..19 {
                let step = match rng.gen_range(0..10) {
                    0..=5 => 0.0,
                    6 | 7 => 1e-3,
                    8 => 0.05,
                    _ if case % 50 == 0 => f64::NAN,
                    _ => 0.0,
                };
                b[2 * i] += step;
            }
            let all = vec![true; 19];
            for (x, y) in [(&a, &b), (&b, &a)] {
                let expected = same_by_definition(disks, x, y, rule.tol);
                assert_eq!(rule.same(disks, x, &all, y, &all), expected, "case {case}");
                let moved = (0..19).any(|i| !stayed(x, y, i, rule.tol));
                let presses = disks.bearing(x, BEARING_FORCE).contains(&true)
                    || disks.bearing(y, BEARING_FORCE).contains(&true);
                seen[match (expected, moved, presses) {
                    (true, false, _) => 0,
                    (false, _, true) => 1,
                    (false, _, false) => 2,
                    (true, true, _) => 3,
                }] += 1;
            }
        }
        assert!(seen.iter().all(|&k| k >= 100), "{seen:?}");
    }

    #[test]
    fn stores_from_before_the_choice_read_as_model_md_rule() {
        let old: Identity = serde_json::from_str(r#"{"rule": "max_displacement", "tol": 1e-4}"#).unwrap();
        assert_eq!(old, Identity::default());
        assert_eq!(old.floppy, Floppy::AllDisks);
    }
}
