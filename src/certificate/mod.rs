//! The domain-of-attraction certificate (pure: no tokio, no MAVLink).
//!
//! Per axis (x, y, z, yaw) the LMIs of one of two formulations are assembled from the params
//! file and solved with clarabel's SDP cones:
//! - [`Formulation::Global`]: a Lur'e-Postnikov/descriptor functional ([`global`]) that, when
//!   feasible, certifies every position error for speeds up to a bound;
//! - [`Formulation::Theorem1`]: the paper's Theorem 1 as reconstructed ([`theorem1`]), which
//!   certifies the level set `Gamma_delta <= 1`.
//!
//! Only solver status `Solved` followed by an eigenvalue re-check of every LMI block makes an
//! axis certified; anything else is a typed refusal kept in the [`Certificate`]. The bridge's
//! acceptance point calls [`Certificate::decide`]; [`load_or_solve`] caches certificates keyed by
//! a stable hash of everything they depend on.

pub mod assumption;
pub mod bounds;
mod cache;
pub mod coupled;
pub mod coupled_symmetry;
mod decide;
pub mod envelope;
pub mod global;
pub mod margins;
pub mod monitor;
pub mod paper;
pub mod reduce;
mod replay;
pub mod sampled;
pub mod sdp;
pub mod theorem1;

pub use crate::params::{CertificateParams, CoupledMode, Formulation, PlantOverride};
pub use assumption::Assumption;
pub use bounds::{axis_plants, AxisPlant};
pub use cache::{cache_key, load_or_solve, CacheOutcome};
pub use decide::{AcceptanceInput, AxisState, Decision, Refusal};

use crate::params::{DelayBounds, Params, ParamsError};
use clarabel::solver::SolverStatus;
use coupled::{CoupledCertificate, CoupledData, CoupledPlant};
use global::{GlobalData, GlobalSolution};
use serde::{Deserialize, Serialize};
use std::time::Instant;
use theorem1::{Theorem1Data, Theorem1Solution};

/// Names of the certified axes, in order.
pub use crate::axis::AXIS_NAMES;

/// Version of the certificate's JSON and of its cache key.
pub const CERTIFICATE_VERSION: u32 = 3;

/// Errors that prevent a certificate from being produced at all (a refusal is not an error).
#[derive(Debug, thiserror::Error)]
pub enum CertificateError {
    /// The params are invalid or the vehicle model cannot be built.
    #[error(transparent)]
    Params(#[from] ParamsError),
    /// The cache could not be read or written.
    #[error("certificate cache {path}: {source}")]
    CacheIo {
        /// The file or directory.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// A certificate could not be serialised.
    #[error("certificate JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// What one axis's certificate covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Region {
    /// Every position error (speeds within the velocity bound).
    Global,
    /// A bounded set of initial conditions (Gamma_delta <= 1).
    Regional,
}

/// Why an axis is or is not certified.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum AxisStatus {
    /// Solved and re-checked.
    Certified,
    /// The solver proved the LMIs infeasible (`Almost...` statuses: at reduced accuracy).
    Infeasible {
        /// Clarabel's status.
        solver_status: String,
    },
    /// The solver stopped without a solution or an infeasibility proof.
    SolverFailed {
        /// Clarabel's status.
        solver_status: String,
    },
    /// The solver said Solved but an LMI block fails the eigenvalue re-check.
    RecheckFailed {
        /// The block.
        block: String,
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
        /// What was required.
        required: f64,
    },
    /// The axis has no proportional gain: nothing drives its error to zero.
    NotControlled,
    /// The thrusters cannot push this axis (an underactuated vehicle): it is not flown and has
    /// no certificate; targets that need it are refused.
    NotActuated,
}

impl AxisStatus {
    /// One line for humans.
    pub fn describe(&self) -> String {
        match self {
            Self::Certified => "certified".into(),
            Self::Infeasible { solver_status } => format!("LMIs infeasible ({solver_status})"),
            Self::SolverFailed { solver_status } => format!("solver failed ({solver_status})"),
            Self::RecheckFailed {
                block,
                min_eigenvalue,
                required,
            } => format!(
                "re-check failed: {block} has eigenvalue {min_eigenvalue:.3e} < {required:.3e}"
            ),
            Self::NotControlled => "axis not controlled (kp = 0)".into(),
            Self::NotActuated => {
                "not actuated: the thrusters cannot push this axis (not flown, no certificate)"
                    .into()
            }
        }
    }

    fn from_solver(status: SolverStatus) -> Self {
        let s = format!("{status:?}");
        match status {
            SolverStatus::PrimalInfeasible
            | SolverStatus::DualInfeasible
            | SolverStatus::AlmostPrimalInfeasible
            | SolverStatus::AlmostDualInfeasible => Self::Infeasible { solver_status: s },
            _ => Self::SolverFailed { solver_status: s },
        }
    }
}

/// The certificate of one axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisCertificate {
    /// x, y, z or yaw.
    pub axis: String,
    /// The formulation.
    pub formulation: Formulation,
    /// Whether the axis is certified.
    pub certified: bool,
    /// Status, with the reason when not certified.
    pub status: AxisStatus,
    /// What is certified (None when not certified).
    pub region: Option<Region>,
    /// theorem1: largest |e0| certified from rest, sqrt(rho / c1).
    pub delta_max: Option<f64>,
    /// global: the speed bound the certificate covers (None: any speed, or not certified).
    pub velocity_bound: Option<f64>,
    /// The assumptions the axis's certificate needs.
    pub assumptions: Vec<Assumption>,
    /// Solver wall time for this axis (ms), all solves included.
    pub solve_ms: f64,
    /// Number of SDP solves.
    pub solves: usize,
    /// The plant bounds used.
    pub plant: AxisPlant,
    /// global: the problem data and decision variables.
    pub global: Option<(GlobalData, GlobalSolution)>,
    /// theorem1: the problem data and decision variables (with the Gamma coefficients).
    pub theorem1: Option<(Theorem1Data, Theorem1Solution)>,
}

impl AxisCertificate {
    /// Whether the law flies this axis: the thrusters can push it and its position gain is
    /// not zero. Only such an axis has a closed loop to certify.
    pub fn flown(&self) -> bool {
        self.status != AxisStatus::NotActuated && self.plant.kp > 0.0
    }
}

/// The certificate of a params file: one per axis plus the overall verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Certificate {
    /// JSON version.
    pub version: u32,
    /// The formulation.
    pub formulation: Formulation,
    /// All four axes certified.
    pub certified: bool,
    /// The weakest region over the axes (None when not certified).
    pub region: Option<Region>,
    /// theorem1: the smallest delta_max over x, y, z (m).
    pub delta_max: Option<f64>,
    /// global: the smallest velocity bound over x, y, z (m/s).
    pub velocity_bound: Option<f64>,
    /// Every assumption the certificate needs, each checked at run time by one check of the
    /// assumption monitor (`vehicle::monitor`).
    pub assumptions: Vec<Assumption>,
    /// Total solver wall time (ms).
    pub solve_ms: f64,
    /// Cache key: stable hash of everything the certificate depends on.
    pub key: String,
    /// The delay bounds certified.
    pub delay: DelayBounds,
    /// Per-axis certificates.
    pub axes: Vec<AxisCertificate>,
    /// Whether targets need the coupled x-y-yaw certificate too (`[certificate] coupled`).
    #[serde(default)]
    pub coupled_required: bool,
    /// The coupled x-y-yaw certificate, when solved.
    #[serde(default)]
    pub coupled: Option<CoupledCertificate>,
}

/// Certifies the four axes of `params` with `formulation`, and the coupled x-y-yaw problem
/// when `[certificate] coupled = "require"`.
pub fn certify(params: &Params, formulation: Formulation) -> Result<Certificate, CertificateError> {
    let plants = axis_plants(params)?;
    let key = cache_key(params, formulation)?;
    let mut cert = certify_plants(
        &plants,
        &params.delay,
        &params.certificate,
        formulation,
        key,
    );
    cert.add_level_assumption(params, &plants)?;
    if params.certificate.coupled == CoupledMode::Require {
        cert.coupled_required = true;
        cert.attach_coupled(certify_coupled(params, &plants)?);
    }
    Ok(cert)
}

/// Solves the coupled x-y-yaw problem for `params` (None: the file has no vehicle model to
/// derive it from, e.g. explicit per-axis plant bounds).
pub fn certify_coupled(
    params: &Params,
    plants: &[AxisPlant],
) -> Result<Option<CoupledCertificate>, CertificateError> {
    let Some(plant) = CoupledPlant::from_params(params)? else {
        return Ok(None);
    };
    let data = CoupledData::new(
        [&plants[0], &plants[1], &plants[3]],
        plant,
        &params.delay,
        &params.certificate,
    );
    Ok(Some(coupled::certify(data)))
}

/// Certifies given per-axis bounds (the margin search and tests call this directly).
pub fn certify_plants(
    plants: &[AxisPlant],
    delay: &DelayBounds,
    cp: &CertificateParams,
    formulation: Formulation,
    key: String,
) -> Certificate {
    let axes: Vec<AxisCertificate> = plants
        .iter()
        .map(|p| certify_axis(p, delay, cp, formulation))
        .collect();
    assemble(axes, *delay, formulation, key)
}

fn assemble(
    axes: Vec<AxisCertificate>,
    delay: DelayBounds,
    formulation: Formulation,
    key: String,
) -> Certificate {
    // The axes the thrusters can push must all be certified; one they cannot push is absent.
    let certified = axes.iter().any(|a| a.status != AxisStatus::NotActuated)
        && axes
            .iter()
            .all(|a| a.certified || a.status == AxisStatus::NotActuated);
    let region = if certified {
        Some(match formulation {
            Formulation::Global => Region::Global,
            Formulation::Theorem1 => Region::Regional,
        })
    } else {
        None
    };
    let min_over = |f: &dyn Fn(&AxisCertificate) -> Option<f64>| -> Option<f64> {
        if !certified {
            return None;
        }
        axes[..3]
            .iter()
            .filter_map(f)
            .fold(None, |acc: Option<f64>, x| {
                Some(acc.map_or(x, |a| a.min(x)))
            })
    };
    let delta_max = min_over(&|a| a.delta_max);
    let velocity_bound = min_over(&|a| a.velocity_bound);
    let mut assumptions = assumption::delay_assumptions(&delay, formulation).to_vec();
    for a in &axes {
        assumptions.extend_from_slice(&a.assumptions);
    }
    Certificate {
        version: CERTIFICATE_VERSION,
        formulation,
        certified,
        region,
        delta_max,
        velocity_bound,
        assumptions,
        solve_ms: axes.iter().map(|a| a.solve_ms).sum(),
        key,
        delay,
        axes,
        coupled_required: false,
        coupled: None,
    }
}

/// Certifies one axis.
pub fn certify_axis(
    plant: &AxisPlant,
    delay: &DelayBounds,
    cp: &CertificateParams,
    formulation: Formulation,
) -> AxisCertificate {
    certify_axis_with(plant, delay, cp, formulation, Variables::Solve)
}

/// Where an axis's decision variables come from.
#[derive(Debug, Clone, Copy)]
enum Variables<'a> {
    /// A fresh solve.
    Solve,
    /// The variables of a cached axis certificate, re-checked on the problem the params derive
    /// (`replay`).
    Cached(&'a AxisCertificate),
}

fn certify_axis_with(
    plant: &AxisPlant,
    delay: &DelayBounds,
    cp: &CertificateParams,
    formulation: Formulation,
    variables: Variables<'_>,
) -> AxisCertificate {
    let mut out = AxisCertificate {
        axis: plant.axis.clone(),
        formulation,
        certified: false,
        status: AxisStatus::NotControlled,
        region: None,
        delta_max: None,
        velocity_bound: None,
        assumptions: assumption::plant_assumptions(axis_of(&plant.axis), plant),
        solve_ms: 0.0,
        solves: 0,
        plant: plant.clone(),
        global: None,
        theorem1: None,
    };
    if !plant.actuated {
        out.status = AxisStatus::NotActuated;
        out.assumptions = vec![Assumption::NotActuated {
            axis: axis_of(&plant.axis),
        }];
        return out;
    }
    if plant.kp <= 0.0 {
        return out;
    }
    match formulation {
        Formulation::Global => {
            let data = GlobalData::new(plant, delay, &cp.virtual_slopes, cp.dissipation);
            let (status, sol, ms, n) = match variables {
                Variables::Solve => {
                    let (status, sol, ms) = solve_global(&data);
                    (status, sol, ms, 1)
                }
                Variables::Cached(c) => replay::global(&data, c),
            };
            out.solve_ms = ms;
            out.solves = n;
            out.status = status;
            if let Some(sol) = sol {
                out.certified = true;
                out.region = Some(Region::Global);
                out.velocity_bound = plant.speed_bound;
                // No speed bound: the damping does not depend on speed, any speed is covered.
                if let Some(bound) = plant.speed_bound {
                    out.assumptions.push(Assumption::Speed {
                        axis: axis_of(&plant.axis),
                        bound,
                    });
                }
                out.global = Some((data, sol));
            }
        }
        Formulation::Theorem1 => {
            let data = Theorem1Data::new(plant, delay, cp.dissipation);
            let (status, sol, ms, n) = match variables {
                Variables::Solve => solve_theorem1(&data),
                Variables::Cached(c) => replay::theorem1(&data, c),
            };
            out.solve_ms = ms;
            out.solves = n;
            out.status = status;
            if let Some(sol) = sol {
                out.certified = true;
                out.region = Some(Region::Regional);
                out.delta_max = Some(sol.delta_max);
                out.assumptions.push(Assumption::Region {
                    axis: axis_of(&plant.axis),
                    c1: sol.c1,
                    c2: sol.c2,
                    rho: sol.rho,
                });
                out.theorem1 = Some((data, sol));
            }
        }
    }
    out
}

/// Solves `problem` and re-checks every block at the solution: the solver vector, or the
/// typed refusal (solver status other than Solved, or a block that fails the re-check).
pub fn solve_checked(problem: &sdp::Problem) -> Result<Vec<f64>, AxisStatus> {
    solve_checked_with(problem, |_| {})
}

/// As [`solve_checked`], with the variables fixed by equalities snapped exactly (`snap`) before
/// the re-check.
pub fn solve_checked_with(
    problem: &sdp::Problem,
    snap: impl FnOnce(&mut [f64]),
) -> Result<Vec<f64>, AxisStatus> {
    let mut out = problem.solve();
    if out.status != SolverStatus::Solved {
        return Err(AxisStatus::from_solver(out.status));
    }
    snap(&mut out.x);
    recheck_status(problem, &out.x)?;
    Ok(out.x)
}

/// Re-checks every block of `problem` at `x`; a failure as the typed refusal.
fn recheck_status(problem: &sdp::Problem, x: &[f64]) -> Result<(), AxisStatus> {
    problem.recheck(x).map_err(|f| AxisStatus::RecheckFailed {
        block: f.block,
        min_eigenvalue: f.min_eigenvalue,
        required: f.required,
    })
}

/// Solves and re-checks one axis's `global` problem.
pub fn solve_global(data: &GlobalData) -> (AxisStatus, Option<GlobalSolution>, f64) {
    let start = Instant::now();
    let (problem, vars) = global::build(data);
    let out = solve_checked(&problem);
    let ms = start.elapsed().as_secs_f64() * 1e3;
    match out {
        Ok(x) => (
            AxisStatus::Certified,
            Some(global::extract(data, &vars, &x)),
            ms,
        ),
        Err(status) => (status, None, ms),
    }
}

/// Solves one axis's `theorem1` problem: a feasibility probe, then a search over
/// sigma = 1/rho for the largest delta_max. Returns (status, solution, ms, solves).
pub fn solve_theorem1(data: &Theorem1Data) -> (AxisStatus, Option<Theorem1Solution>, f64, usize) {
    let start = Instant::now();
    let mut solves = 0;
    let mut attempt = |sigma: Option<f64>| -> Result<Theorem1Solution, AxisStatus> {
        solves += 1;
        let (problem, vars) = theorem1::build(data, sigma);
        let mut out = problem.solve();
        if out.status != SolverStatus::Solved {
            return Err(AxisStatus::from_solver(out.status));
        }
        for (v, val) in theorem1::fixed_values(data, &vars) {
            out.x[v] = val;
        }
        recheck_status(&problem, &out.x)?;
        Ok(theorem1::extract(
            data,
            &vars,
            sigma.unwrap_or(f64::INFINITY),
            &out.x,
        ))
    };
    // Phi's feasibility does not depend on sigma except through H: probe with H free.
    if let Err(status) = attempt(None) {
        let ms = start.elapsed().as_secs_f64() * 1e3;
        return (status, None, ms, solves);
    }
    // With W = k and H_k = -k fixed, the containment needs T^2 sigma >= k + H_alpha^2 / kappa_min,
    // and feasibility is monotone in sigma: bisect (in log sigma) for the smallest feasible
    // sigma, i.e. the largest level rho = 1/sigma and delta_max = sqrt(rho / c1).
    let floor = data.kp / (data.saturation * data.saturation);
    let mut best: Option<(f64, Theorem1Solution)> = None;
    let mut last_err = None;
    let mut hi = floor * 1.01;
    for _ in 0..40 {
        match attempt(Some(hi)) {
            Ok(sol) => {
                best = Some((hi, sol));
                break;
            }
            Err(e) => last_err = Some(e),
        }
        hi *= 2.0;
    }
    if best.is_some() {
        let mut lo = floor;
        while hi / lo > 1.0 + 1e-3 {
            let mid = (lo * hi).sqrt();
            match attempt(Some(mid)) {
                Ok(sol) => {
                    hi = mid;
                    best = Some((mid, sol));
                }
                Err(_) => lo = mid,
            }
        }
    }
    let ms = start.elapsed().as_secs_f64() * 1e3;
    match best {
        Some((_, sol)) => (AxisStatus::Certified, Some(sol), ms, solves),
        None => (
            last_err.unwrap_or(AxisStatus::SolverFailed {
                solver_status: "no sigma gave a solution".into(),
            }),
            None,
            ms,
            solves,
        ),
    }
}

/// The axis an [`AxisPlant`] names (its names are [`AXIS_NAMES`]).
fn axis_of(name: &str) -> crate::axis::Axis {
    crate::axis::Axis::ALL
        .into_iter()
        .find(|a| a.name() == name)
        .unwrap_or(crate::axis::Axis::X)
}

impl Certificate {
    /// Adds the level-attitude envelope of the per-axis decomposition for the vehicle of
    /// `params` (`assumption::level_tilt`).
    pub(crate) fn add_level_assumption(
        &mut self,
        params: &Params,
        plants: &[AxisPlant],
    ) -> Result<(), CertificateError> {
        let model = params.model()?;
        self.assumptions.push(Assumption::Level {
            max_tilt: assumption::level_tilt(&model, plants),
        });
        Ok(())
    }

    /// Keeps a coupled result; when the coupled certificate is required, the overall verdict
    /// and assumptions follow it.
    pub fn attach_coupled(&mut self, coupled: Option<CoupledCertificate>) {
        if self.coupled_required {
            let ok = coupled.as_ref().is_some_and(|c| c.certified);
            self.certified &= ok;
            if !ok {
                self.region = None;
                self.velocity_bound = None;
                self.delta_max = None;
            }
            if let Some(c) = &coupled {
                self.solve_ms += c.solve_ms;
                self.assumptions.extend_from_slice(&c.assumptions);
            }
        }
        self.coupled = coupled;
    }

    /// Re-assembles every certified axis's LMIs from the stored data and re-checks the stored
    /// decision variables with eigenvalues (used when a certificate is read from a cache).
    pub fn verify(&self) -> Result<(), String> {
        for a in &self.axes {
            if !a.certified {
                continue;
            }
            if let Some((data, sol)) = &a.global {
                let (p, _) = global::build(data);
                p.recheck(&sol.raw)
                    .map_err(|f| format!("{}: {} ({:.3e})", a.axis, f.block, f.min_eigenvalue))?;
            } else if let Some((data, sol)) = &a.theorem1 {
                let (p, _) = theorem1::build(data, Some(1.0 / sol.rho));
                p.recheck(&sol.raw)
                    .map_err(|f| format!("{}: {} ({:.3e})", a.axis, f.block, f.min_eigenvalue))?;
            } else {
                return Err(format!("{}: certified without decision variables", a.axis));
            }
        }
        if let Some(c) = self.coupled.as_ref().filter(|c| c.certified) {
            let raw = c
                .raw
                .as_ref()
                .ok_or("coupled: certified without decision variables")?;
            let (p, _) = coupled::build(&c.data);
            p.recheck(raw)
                .map_err(|f| format!("coupled: {} ({:.3e})", f.block, f.min_eigenvalue))?;
        }
        Ok(())
    }

    /// The first actuated axis that is not certified, with its reason.
    pub fn first_failure(&self) -> Option<(usize, &AxisCertificate)> {
        self.axes
            .iter()
            .enumerate()
            .find(|(_, a)| !a.certified && a.status != AxisStatus::NotActuated)
    }
}
