//! When two configurations are the same state (paper eqn 7, model.md section 3). One rule for
//! minima and saddles.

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

/// The identity rule with its tolerance (1e-4 in the paper).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Identity {
    pub rule: IdentityRule,
    pub tol: f64,
}

impl Default for Identity {
    fn default() -> Self {
        Self {
            rule: IdentityRule::MaxDisplacement,
            tol: 1e-4,
        }
    }
}

fn disp2(a: &[f64], b: &[f64], i: usize) -> f64 {
    let dx = a[2 * i] - b[2 * i];
    let dy = a[2 * i + 1] - b[2 * i + 1];
    dx * dx + dy * dy
}

impl Identity {
    /// Whether the `new` configuration (with its rattler mask) is the same state as the `known`
    /// one. The reference rule is not symmetric, hence the names.
    pub fn same(&self, new: &[f64], new_rattlers: &[bool], known: &[f64], known_rattlers: &[bool]) -> bool {
        let n = new.len() / 2;
        match self.rule {
            IdentityRule::MaxDisplacement => {
                let any = (0..n).any(|i| !new_rattlers[i] || !known_rattlers[i]);
                (0..n)
                    .filter(|&i| !any || !new_rattlers[i] || !known_rattlers[i])
                    .all(|i| disp2(new, known, i) < self.tol)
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
