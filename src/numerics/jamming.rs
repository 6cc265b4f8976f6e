//! Contacts, rattlers and the jammed / floppy / unstable label of a disk packing (model.md
//! section 2).

use super::linalg::eigenvalues;
use crate::model::{HertzDisks, Landscape};

/// Eigenvalues of the rattler-free Hessian at or below this are zero modes: the packing is not
/// mechanically stable (model.md section 2).
pub const JAMMED_EIGENVALUE: f64 = 1e-12;

/// How a minimum is classified.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Label {
    /// Some disks remain after rattler removal and their Hessian is positive definite.
    Jammed,
    /// Every disk is a rattler.
    Floppy,
    /// Disks remain but their Hessian has an eigenvalue at or below the threshold.
    Unstable,
}

impl Label {
    pub fn as_str(self) -> &'static str {
        match self {
            Label::Jammed => "jammed",
            Label::Floppy => "floppy",
            Label::Unstable => "unstable",
        }
    }
}

impl Label {
    /// The static name of a label given by name ("unstable" for anything unknown).
    pub fn from_str_static(s: &str) -> &'static str {
        s.parse::<Label>().map_or("unstable", Label::as_str)
    }
}

impl std::str::FromStr for Label {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "jammed" => Ok(Label::Jammed),
            "floppy" => Ok(Label::Floppy),
            "unstable" => Ok(Label::Unstable),
            other => Err(format!("unknown label {other:?}")),
        }
    }
}

/// The result of the jamming analysis of one configuration.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Jamming {
    /// `rattlers[i]` is true when disk i was removed.
    pub rattlers: Vec<bool>,
    /// Contacts (other disks and walls) of each disk before any removal.
    pub contacts: Vec<usize>,
    /// Overlapping pairs and wall contacts before any removal.
    pub pair_contacts: usize,
    pub wall_contacts: usize,
    pub label: Label,
    /// Eigenvalues of the Hessian of the non-rattler disks alone, ascending (empty when floppy).
    pub eigenvalues: Vec<f64>,
}

impl Jamming {
    pub fn min_eigenvalue(&self) -> Option<f64> {
        self.eigenvalues.first().copied()
    }
    pub fn rattler_indices(&self) -> Vec<usize> {
        (0..self.rattlers.len()).filter(|&i| self.rattlers[i]).collect()
    }
    pub fn non_rattlers(&self) -> Vec<usize> {
        (0..self.rattlers.len()).filter(|&i| !self.rattlers[i]).collect()
    }
}

/// Recursive rattler removal: disks with fewer than 3 contacts (other disks and walls) are removed,
/// contacts with removed disks stop counting, until no disk is removed. The result is the unique
/// largest set in which every disk has 3 or more contacts, so the order of removal is irrelevant.
/// Returns the rattler mask and the contact count of each disk before removal.
pub fn rattlers(disks: &HertzDisks, x: &[f64]) -> (Vec<bool>, Vec<usize>) {
    let (removed, initial, _, _) = rattlers_and_counts(disks, x);
    (removed, initial)
}

fn rattlers_and_counts(disks: &HertzDisks, x: &[f64]) -> (Vec<bool>, Vec<usize>, usize, usize) {
    let n = disks.n();
    let crate::model::Contacts { pairs, walls } = disks.contacts(x);
    let mut count = vec![0usize; n];
    let mut neighbours = vec![Vec::new(); n];
    for &(i, j) in &pairs {
        count[i] += 1;
        count[j] += 1;
        neighbours[i].push(j);
        neighbours[j].push(i);
    }
    for &(i, _) in &walls {
        count[i] += 1;
    }
    let initial = count.clone();
    let mut removed = vec![false; n];
    let mut stack: Vec<usize> = (0..n).filter(|&i| count[i] < 3).collect();
    while let Some(i) = stack.pop() {
        if removed[i] {
            continue;
        }
        removed[i] = true;
        for &j in &neighbours[i] {
            if !removed[j] {
                count[j] -= 1;
                if count[j] == 2 {
                    stack.push(j);
                }
            }
        }
    }
    (removed, initial, pairs.len(), walls.len())
}

/// Rattlers, then the label from the eigenvalues of the Hessian of the remaining disks with the
/// rattlers deleted from the system (their contacts no longer count).
///
/// A state with a non-finite coordinate is labelled unstable (its eigenvalues are NaN): it is no
/// minimum, and never explored.
pub fn analyse(disks: &HertzDisks, x: &[f64]) -> Jamming {
    analyse_counted(disks, x).0
}

/// [`analyse`] and the Hessians it took: one, of the non-rattlers, unless there are none or a
/// coordinate is not finite.
pub fn analyse_counted(disks: &HertzDisks, x: &[f64]) -> (Jamming, u64) {
    let (rattlers, contacts, pair_contacts, wall_contacts) = rattlers_and_counts(disks, x);
    if x.iter().any(|v| !v.is_finite()) {
        let j = Jamming {
            rattlers,
            contacts,
            pair_contacts,
            wall_contacts,
            label: Label::Unstable,
            eigenvalues: vec![f64::NAN],
        };
        return (j, 0);
    }
    let keep: Vec<usize> = (0..disks.n()).filter(|&i| !rattlers[i]).collect();
    if keep.is_empty() {
        let j = Jamming {
            rattlers,
            contacts,
            pair_contacts,
            wall_contacts,
            label: Label::Floppy,
            eigenvalues: Vec::new(),
        };
        return (j, 0);
    }
    let sub = disks.subsystem(&keep);
    let xs: Vec<f64> = keep.iter().flat_map(|&i| [x[2 * i], x[2 * i + 1]]).collect();
    let eigenvalues = eigenvalues(sub.hessian(&xs));
    let label = if eigenvalues[0] > JAMMED_EIGENVALUE {
        Label::Jammed
    } else {
        Label::Unstable
    };
    let j = Jamming {
        rattlers,
        contacts,
        pair_contacts,
        wall_contacts,
        label,
        eigenvalues,
    };
    (j, 1)
}
