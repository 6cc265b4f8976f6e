//! Every parameter of the method, with the paper's values and the fast mode's.

use crate::numerics::identity::Identity;
use crate::numerics::saddle::RefineParams;
use crate::numerics::string::ClimbParams;

/// Which variant of the method.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The paper's method: explicit Euler everywhere, 30-image climbing strings converged to the
    /// paper's tolerance, 60-image relaxed strings for the descent.
    Paper,
    /// Fewer images, a Newton-type hand-off once the climbing image has index 1, a single
    /// gradient-flow descent per side with a Newton polish.
    #[default]
    Fast,
}

/// How the strings of one minimum choose their kicks.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Kicks {
    /// Each string draws its disk and its direction on its own (the paper). Absent in the
    /// parameters of stores made before stratified kicks existed, so they resume as they began.
    #[default]
    Random,
    /// The strings share the kicked disks out in turn, in an order shuffled once per minimum,
    /// and each disk's directions in equal sectors from a random phase, one direction drawn
    /// uniformly in each: each string's kick is uniform, as with `Random`. Every
    /// disk gets its share, and its kicks cannot crowd one side while another goes untried: the
    /// largest empty arc among `m` iid directions is `H_m / m` of the circle on average (`H_m`
    /// the harmonic number; `H_8 / 8 = 0.34`), among stratified ones at most `2 / m` (0.25).
    Stratified,
}

/// How to minimise from an arbitrary configuration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MinimizeParams {
    pub method: Method,
    /// Step of explicit Euler (paper: 0.1), the initial step of FIRE.
    pub dt: f64,
    /// Stop when every force component is below this (paper: 1e-7).
    pub ftol: f64,
    pub max_iter: u64,
    /// End with a Newton polish to a max force near machine precision.
    pub polish: bool,
}

impl MinimizeParams {
    pub fn for_method(method: Method) -> Self {
        Self {
            method,
            dt: 0.1,
            ftol: 1e-7,
            max_iter: 2_000_000,
            polish: method == Method::Fast,
        }
    }
}

/// When a climbing string hands its climbing image to the saddle refinement (fast mode).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandOff {
    /// Test every this many iterations.
    pub every: u64,
    /// Only when the climbing image's largest force component is below this. Fast mode's 1e-5
    /// (1e-4 before session 18): from a climbing image at 1e-4, P-RFO reaches saddles that the
    /// string itself would not (more unique saddles, with higher barriers than paper mode's); at
    /// 1e-5 the barriers' distribution is closer to paper mode's and fewer Hessians are
    /// computed, for about 10% more force evaluations and the same wall time (docs/performance.md,
    /// session 18).
    pub max_force: f64,
    /// Eigenvalues below `-negative_tol` count as negative in the test. Fast mode's 3e-5: a
    /// contact that closes at the saddle gives a second negative mode that rises to 0 as the
    /// climbing image nears the saddle (its stiffness goes as `delta^(1/4)`), and the string
    /// creeps for hundreds of iterations through modes of -1e-5 to -1e-6 that P-RFO, which
    /// leaves soft modes alone, already crosses; stored saddles' unstable modes are below -8e-5
    /// (3 of the paper job's 1898 above -1e-4, none above -3e-5).
    pub negative_tol: f64,
    /// And the unstable mode's overlap `|v . tau|` with the string's tangent is at least this
    /// (without it, the hand-off lands on index-2 and index-3 points: model.md section 8).
    pub min_overlap: f64,
    /// The refined saddle may be at most this far (largest disk displacement) from the climbing
    /// image handed off.
    pub max_move: f64,
    /// If set, every failed test doubles the interval between tests, up to this many
    /// iterations. A test costs a Hessian and its eigendecomposition (for 19 disks about as
    /// much as 20 iterations of a 16-image string); strings that slide along a ridge with two
    /// negative modes fail it for thousands of iterations. None (the default): every `every`.
    #[serde(default)]
    pub backoff: Option<u64>,
    /// Accept a refined saddle only if the descent from its near side (the start's side of its
    /// unstable mode) comes back to the start; else the string climbs on, and a refinement that
    /// lands on a saddle already refused is refused without another descent. The paper's string
    /// cannot stop at a saddle whose path from the start crosses a lower barrier: as its images
    /// relax, the lower barrier shows as a decrease of the energy along the string, which is
    /// truncated there (model.md section 4), and it climbs to that barrier instead. A hand-off
    /// can catch the climbing image near the higher saddle before that happens. The descent is the
    /// near-side descent of [`connect`](crate::explore::connect), ended early once its energy is
    /// below the start's. Fast mode's default below [`NEAR_SIDE_MAX_DISKS`] since session 21: on
    /// the job's first 20 minima (saddles told apart with `floppy: contacts`) the strings' unique
    /// saddles fall from 267 to 211 (paper mode: 196), the KS distance of their barriers from
    /// paper mode's from 0.122 to 0.051, and with paper mode's kicks 90.4% of the strings that
    /// both modes verify reach the saddle paper mode's string reaches (85.2% without), for about
    /// 31% more force evaluations per verified saddle; the paper job's edges whose near side
    /// returns to the start rise from 75% to 93% (docs/performance.md, session 21). False (stores
    /// made before it): no such check.
    #[serde(default)]
    pub near_side: bool,
}

/// The descent from a saddle to the minima on both sides (model.md section 5).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DescentParams {
    /// Push past the saddle along its unstable mode before descending (reference code: 0.01). A
    /// push that does not go downhill is grown tenfold up to 0.01, then halved.
    pub push: f64,
    /// Images of the relaxed string (paper mode; twice the climbing images: 60).
    pub images: usize,
    pub dt: f64,
    /// Stop when the largest coordinate change in one step is below this (paper: 1e-7).
    pub step_tol: f64,
    /// Step cap (paper: 1e5).
    pub max_iter: u64,
    /// Cuts at a second maximum before giving up on the one-transition check.
    pub max_cuts: u64,
    /// Polish the far minimum with Newton (and hand over from gradient descent once the max
    /// force is below `handoff_force`).
    pub polish: bool,
    pub handoff_force: f64,
    /// A polished minimum counts as converged below this max force.
    pub polish_accept: f64,
    /// The polish may move no disk further than this; else the descent goes on first.
    pub polish_max_move: f64,
    /// Integrate the single descents with Dormand-Prince 5(4) at this absolute and relative
    /// tolerance instead of explicit Euler with `dt` (fast mode). `max_iter` then caps the steps
    /// tried, accepted or rejected, of Dormand-Prince and ROS2 together.
    pub flow_tol: Option<f64>,
    /// With `flow_tol`: a descent still going after `stiff.after_steps` Dormand-Prince steps goes
    /// on with the L-stable ROS2 (`flow::stiff_flow_observed`). Absent (no switch) in the
    /// parameters of stores made before it existed, so they resume as they began.
    #[serde(default)]
    pub stiff: Option<StiffFlow>,
}

/// The switch of a descent to a stiff integrator.
///
/// Near a marginally jammed minimum the Hessian's condition number reaches 1e4 and more: an
/// explicit method's step is held at its stability limit `~3.3 / lambda_max` while the flow
/// creeps along the softest mode at rate `lambda_min`, tens of thousands of steps. ROS2's step is
/// limited only by accuracy along the slow modes, at the price of two solves with a Cholesky
/// factorisation per step, and a Hessian with a new factorisation every few steps (together
/// about 15 gradients' worth at 19 disks), so it pays only once a descent is long.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StiffFlow {
    /// Dormand-Prince steps before the switch (0: ROS2 from the start).
    pub after_steps: u64,
    /// ROS2's absolute and relative tolerance. Its error estimate is that of the embedded
    /// first-order step, larger than the error of the second-order step it takes.
    pub tol: f64,
    /// Only systems of at most this many coordinates switch: a step's dense Hessian and
    /// factorisation cost `O(dim^3)` against the explicit step's `O(dim)`. The scaling benchmark
    /// measured the descents 3 times slower with the switch at 128 coordinates (64 disks) and
    /// faster at 38 (19 disks); between them it is untested. 0: never switch.
    pub max_dim: usize,
}

/// Every parameter of a search from one minimum.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchParams {
    pub method: Method,
    pub climb: ClimbParams,
    /// Size of the kick of one disk that starts a string (paper: 0.04).
    pub kick: f64,
    /// Kick any disk (the paper) or only non-rattlers of the minimum (a kicked rattler moves
    /// nothing and the string ends at once at an index-0 point).
    pub kick_rattlers: bool,
    #[serde(default)]
    pub kicks: Kicks,
    pub hand_off: Option<HandOff>,
    pub refine: RefineParams,
    /// At a refined saddle (max force below `refine.accept`), eigenvalues below `-negative_tol`
    /// are negative. The residual tangential mode of a rattler is about `-f/r`, below 1e-11 at such
    /// a point, while the unstable modes of real saddles are -1e-4 to -1e-2 (reference case);
    /// 1e-8 sits between them with three orders of magnitude to spare on either side.
    pub negative_tol: f64,
    /// The reference code's rule at the unrefined climbing image (1e-12), recorded alongside.
    pub reference_negative_tol: f64,
    pub identity: Identity,
    pub descent: DescentParams,
}

impl SearchParams {
    /// The paper's method and values.
    pub fn paper() -> Self {
        Self {
            method: Method::Paper,
            climb: ClimbParams::default(),
            kick: 0.04,
            kick_rattlers: true,
            kicks: Kicks::Random,
            hand_off: None,
            refine: RefineParams::default(),
            negative_tol: 1e-8,
            reference_negative_tol: 1e-12,
            identity: Identity::default(),
            descent: DescentParams {
                push: 0.01,
                images: 60,
                dt: 0.1,
                step_tol: 1e-7,
                max_iter: 100_000,
                max_cuts: 5,
                polish: false,
                handoff_force: 1e-6,
                polish_accept: 1e-12,
                polish_max_move: 1e-3,
                flow_tol: None,
                stiff: None,
            },
        }
    }

    /// The fast method: stratified kicks of non-rattlers; 16 images; an adaptive climbing step (at
    /// most 1.6 / lambda_max of the start's Hessian and 1.0, and no disk moving more than 1e-3 in
    /// one step); a cap of 5000
    /// iterations; hand-off to P-RFO at index 1 (modes above -3e-5 not counted) once the
    /// climbing image's max force is below 1e-5, a P-RFO which may take 2 steps that raise |g|
    /// and takes Newton steps without a decomposition once it is in the quadratic regime, and a
    /// hand-off only to a saddle whose near side descends back to the start;
    /// single descents with a Newton polish.
    /// Chosen on the tradeoff benchmark's minima with `examples/tune.rs` (3 minima x 128
    /// strings against paper mode's saddles; the numbers are in the README): the adaptive step
    /// costs 4 times fewer evaluations per verified saddle than a fixed dt 0.2, reaches more
    /// saddles (fewer climbs through a wall) and re-finds as many of paper mode's; 12 and 8
    /// images are cheaper but re-find fewer, and 8 find saddles whose near side does not lead
    /// back to the start; a larger `nu` sends more strings through the walls. The cap (2e4
    /// before session 14): the strings past 5000 iterations are mostly climbing images that cycle
    /// (truncated, climbing again) near contacts that open and close; on the paper job's 150
    /// minima they took 19% of the strings' force evaluations and found 1.7% of the unique
    /// saddles, each at 12 times the average cost.
    pub fn fast() -> Self {
        let paper = Self::paper();
        Self {
            method: Method::Fast,
            climb: ClimbParams {
                images: 16,
                dt: 1.0,
                max_iter: fast_climb_cap(19),
                truncation_tol: 1e-13,
                max_move: Some(1e-3),
                stability: Some(1.6),
                ..paper.climb
            },
            kick_rattlers: false,
            kicks: Kicks::Stratified,
            hand_off: Some(HandOff {
                every: 20,
                max_force: 1e-5,
                negative_tol: 3e-5,
                min_overlap: 0.5,
                max_move: 0.1,
                backoff: Some(160),
                near_side: true,
            }),
            refine: RefineParams {
                uphill_steps: 2,
                newton_tail: true,
                ..paper.refine
            },
            descent: DescentParams {
                images: 32,
                max_iter: 30_000,
                polish: true,
                flow_tol: Some(1e-8),
                stiff: Some(StiffFlow {
                    after_steps: 1000,
                    tol: 1e-7,
                    max_dim: 64,
                }),
                ..paper.descent
            },
            ..paper
        }
    }

    /// The method's parameters for the paper's 19 disks.
    pub fn for_method(method: Method) -> Self {
        match method {
            Method::Paper => Self::paper(),
            Method::Fast => Self::fast(),
        }
    }

    /// The method's parameters for a system of `disks` disks: fast mode's iteration cap is
    /// [`fast_climb_cap`]`(disks)`, and it checks a hand-off's near side below
    /// [`NEAR_SIDE_MAX_DISKS`]; the rest does not depend on the size.
    pub fn for_system(method: Method, disks: usize) -> Self {
        let mut p = Self::for_method(method);
        if method == Method::Fast {
            p.climb.max_iter = fast_climb_cap(disks);
            if let Some(h) = p.hand_off.as_mut() {
                h.near_side = disks < NEAR_SIDE_MAX_DISKS;
            }
        }
        p
    }
}

/// Fast mode checks a hand-off's near side ([`HandOff::near_side`]) below this many disks. The
/// check descends once per verified string: at 19 disks it costs the paper job a third more time,
/// at 64 disks 45% more CPU per verified saddle, at 256 disks 74% more (64 strings of the scaling
/// benchmark, session 21), where the descents' Newton polishes decompose dense Hessians. No size
/// between 64 and 256 was measured: 96, where the Hessians' solvers switch to faer's, is a
/// choice, not a measured crossover. From there on the check is off unless a job sets it.
pub const NEAR_SIDE_MAX_DISKS: usize = 96;

/// Fast mode's iteration cap of a climbing string for `disks` disks: `5000 sqrt(disks / 19)`
/// rounded up to a thousand, at least 5000 and at most 2e4 (the cap of every size before
/// session 14). The median iterations of verified strings grow about as `sqrt(N)` (767, 1108 and
/// 2691 at N = 19, 64 and 256: `examples/tune.rs` on the tradeoff benchmark's 10 minima, and the
/// scaling benchmark's strings with the cap of 2e4), and at 256 disks a quarter of them take more
/// than 5000: 5000 (19 disks), 10,000 (64), 19,000 (256).
pub fn fast_climb_cap(disks: usize) -> u64 {
    let thousands = (5.0 * (disks as f64 / 19.0).sqrt()).ceil() as u64;
    (1000 * thousands).clamp(5_000, 20_000)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fast_cap_grows_with_the_system_and_paper_mode_keeps_its_own() {
        assert_eq!(SearchParams::fast().climb.max_iter, 5_000);
        let caps: Vec<u64> = [2, 19, 20, 64, 256, 1024, 100_000]
            .iter()
            .map(|&n| SearchParams::for_system(Method::Fast, n).climb.max_iter)
            .collect();
        assert_eq!(caps, [5_000, 5_000, 6_000, 10_000, 19_000, 20_000, 20_000]);
        // Nothing but the cap and the near-side check depends on the size.
        for n in [19, 95, 96, 256] {
            assert_eq!(SearchParams::for_system(Method::Paper, n), SearchParams::paper());
            let fast = SearchParams::for_system(Method::Fast, n);
            let h = fast.hand_off.expect("fast mode hands off");
            assert_eq!(h.near_side, n < NEAR_SIDE_MAX_DISKS, "{n} disks");
            assert_eq!(
                SearchParams {
                    climb: ClimbParams {
                        max_iter: 5_000,
                        ..fast.climb
                    },
                    hand_off: Some(HandOff { near_side: true, ..h }),
                    ..fast
                },
                SearchParams::fast()
            );
        }
    }

    #[test]
    fn parameters_stored_before_the_stiff_switch_and_stratified_kicks_read_as_without_them() {
        let mut v = serde_json::to_value(SearchParams::fast()).expect("encodes");
        assert!(v["descent"]["stiff"].is_object());
        v["descent"].as_object_mut().expect("an object").remove("stiff");
        v.as_object_mut().expect("an object").remove("kicks");
        let old: SearchParams = serde_json::from_value(v).expect("decodes");
        assert_eq!(old.descent.stiff, None);
        assert_eq!(old.kicks, Kicks::Random);
        assert_eq!(
            SearchParams {
                descent: DescentParams {
                    stiff: SearchParams::fast().descent.stiff,
                    ..old.descent
                },
                kicks: Kicks::Stratified,
                ..old
            },
            SearchParams::fast()
        );
    }
}
