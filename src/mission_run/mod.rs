//! `rovbridge sim --mission FILE`: flies a QGroundControl mission headless and answers pass or
//! fail, for CI (as ArduPilot's autotest flies its vehicles in SITL).
//!
//! The plan is read ([`plan`]), the vehicle starts at its planned home (or `--home`), a plan
//! whose waypoints lie farther than `--max-plan-distance` from the start is refused with the
//! distance, and the flight ([`flight`]) runs the simulated vehicle, the bridge and a ground
//! station ([`client`]) on one simulated clock. The outcome is written as JSON and JUnit XML
//! ([`report`]), the trajectory as CSV, and returned as the exit code: 0 passed, 10 a waypoint
//! or the mission not done in time, 11 a refusal, 12 a failsafe, 13 the envelope broken.
//!
//! `--repeat N` flies the mission N times with the link seeds S, S+1, ... on every core and
//! reports the worst run; with `--plant-corners` each seed is flown at each corner of the plant
//! ranges the certificate claims ([`corners`]), and the worst run names its corner.

pub mod client;
pub mod corners;
pub mod flight;
pub mod plan;
pub mod report;

use crate::params::{
    parse_directed_delay, parse_directed_probability, DelaySpec, Directed, Params,
};
use crate::vehicle::geo::Origin;
use crate::vehicle::CertificateGate;
use anyhow::Context;
use flight::{Flight, Limits};
use report::{Failure, FailureKind, Report};
use std::path::{Path, PathBuf};

/// The mission runner's options of `rovbridge sim`.
#[derive(Debug, Clone, clap::Args)]
pub struct MissionArgs {
    /// Fly this mission headless (QGroundControl `.plan` or `QGC WPL 110`) and exit with its
    /// verdict: 0 passed, 10 not done in time, 11 refused, 12 failsafe, 13 envelope broken.
    #[arg(long, value_name = "FILE")]
    pub mission: Option<PathBuf>,
    /// Start the vehicle here instead of the plan's planned home (degrees).
    #[arg(long, value_name = "LAT,LON", value_parser = parse_lat_lon, allow_hyphen_values = true)]
    pub home: Option<[f64; 2]>,
    /// Refuse a plan with a waypoint farther than this from the start (m, horizontal).
    #[arg(long, value_name = "M", default_value_t = 1000.0)]
    pub max_plan_distance: f64,
    /// Fail when the mission has not completed after this much simulated time (s).
    #[arg(long, value_name = "S", default_value_t = 1800.0)]
    pub time_limit: f64,
    /// Fail when a waypoint is not reached this long after it became current (simulated s).
    /// Default: 60 s plus its hold time plus 10 s per metre of its leg.
    #[arg(long, value_name = "S")]
    pub waypoint_timeout: Option<f64>,
    /// Fail when the vehicle tilts more than this from vertical (degrees).
    #[arg(long, value_name = "DEG", default_value_t = 30.0)]
    pub max_tilt_deg: f64,
    /// Fail when the vehicle moves faster than this (m/s).
    #[arg(long, value_name = "M_S", default_value_t = 1.5)]
    pub max_speed: f64,
    /// Write the report here: JUnit XML if the name ends in `.xml`, else JSON (repeatable).
    #[arg(long, value_name = "FILE")]
    pub report: Vec<PathBuf>,
    /// Write the plant's trajectory as CSV (input of `rovbridge plot`); the worst run's in a
    /// sweep.
    #[arg(long, value_name = "FILE")]
    pub trajectory: Option<PathBuf>,
    /// Fly the mission this many times with the link seeds SEED, SEED+1, ... in parallel and
    /// report the worst run.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub repeat: u32,
    /// Also vary the simulated plant: fly each seed at each of the four corners of the
    /// certificate's inertia and damping ranges (the bridge keeps its nominal model), and report
    /// the worst run with its corner.
    #[arg(long)]
    pub plant_corners: bool,
}

fn parse_lat_lon(s: &str) -> Result<[f64; 2], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [lat, lon] if (-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon) => {
            Ok([lat, lon])
        }
        _ => Err(format!("{s:?}: expected LAT,LON in degrees")),
    }
}

/// How the simulation is run and its link (from `rovbridge sim`'s other flags).
#[derive(Debug, Clone)]
pub struct SimSetup {
    /// The params file.
    pub params: PathBuf,
    /// As fast as the machine allows; else paced at `speedup`.
    pub lockstep: bool,
    /// Real-time speed-up when not in lockstep.
    pub speedup: f64,
    /// `--link-delay` values.
    pub link_delay: Vec<String>,
    /// `--link-loss` values.
    pub link_loss: Vec<String>,
    /// `--link-seed` / `--seed`.
    pub link_seed: Option<u64>,
}

/// Runs the mission (or the sweep) and returns the exit code.
pub fn run(args: &MissionArgs, setup: &SimSetup) -> anyhow::Result<i32> {
    let file = args.mission.as_ref().context("--mission FILE")?;
    let text =
        std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
    let plan = plan::parse(&text).with_context(|| format!("reading {}", file.display()))?;
    let name = file.file_name().map_or_else(
        || file.display().to_string(),
        |n| n.to_string_lossy().into(),
    );
    let params = Params::load(&setup.params)
        .with_context(|| format!("loading {}", setup.params.display()))?;
    let delays: Vec<Directed<DelaySpec>> = parse_all(&setup.link_delay, parse_directed_delay)?;
    let losses: Vec<Directed<f64>> = parse_all(&setup.link_loss, parse_directed_probability)?;
    let mut sim_params = params.clone();
    sim_params.link.apply_cli(setup.link_seed, &delays, &losses);
    sim_params
        .validate()
        .context("parameters after the --link-* flags")?;
    if args.repeat == 0 {
        anyhow::bail!("--repeat must be at least 1");
    }
    let [lat, lon] = args.home.unwrap_or([plan.home[0], plan.home[1]]);
    let origin = Origin::from_int(
        (lat * 1e7).round() as i32,
        (lon * 1e7).round() as i32,
        (plan.home[2] * 1e3).round() as i32,
    )
    .map_err(anyhow::Error::msg)?;
    let limits = Limits {
        time_limit: args.time_limit,
        waypoint_timeout: args.waypoint_timeout,
        max_tilt: args.max_tilt_deg.to_radians(),
        max_speed: args.max_speed,
        speedup: (!setup.lockstep).then_some(setup.speedup),
        progress: args.repeat == 1,
    };
    let cache = crate::vehicle::cache_dir(&setup.params);
    let certifier = move |p: &Params| {
        CertificateGate::solve(p, &cache)
            .map(|g| Box::new(g) as Box<dyn crate::vehicle::TargetGate>)
    };
    let far = too_far(&plan, &origin, args.max_plan_distance).map_err(anyhow::Error::msg)?;
    let fly_run = |run: &SweepRun| -> anyhow::Result<Flight> {
        let mut p = match run.plant {
            Some(corner) => corner.apply(&sim_params),
            None => sim_params.clone(),
        };
        p.link.seed = run.seed;
        if let Some(reason) = &far {
            return Ok(refused_plan(&name, run.seed, &origin, reason));
        }
        let gate = CertificateGate::for_params(&params, &setup.params);
        let mut flight = flight::fly(
            &name,
            &plan,
            origin,
            &params,
            Box::new(gate),
            &certifier,
            &p,
            &limits,
        )?;
        flight.report.plant = run.plant;
        Ok(flight)
    };
    let seed0 = sim_params.link.seed;
    let plants = if args.plant_corners {
        corners::corners(&params)
            .map_err(anyhow::Error::msg)?
            .into_iter()
            .map(Some)
            .collect()
    } else {
        vec![None]
    };
    let runs: Vec<SweepRun> = (0..u64::from(args.repeat))
        .flat_map(|i| {
            plants.iter().map(move |&plant| SweepRun {
                seed: seed0.wrapping_add(i),
                plant,
            })
        })
        .collect();
    let (worst, sweep) = if runs.len() == 1 {
        (fly_run(&runs[0])?, None)
    } else {
        // The first run alone: it solves (and caches) the certificate if it has to.
        let flights = sweep_flights(&runs, &fly_run)?;
        let summary: Vec<_> = flights.iter().map(|f| summary_of(&f.report)).collect();
        let worst = flights
            .into_iter()
            .max_by(|a, b| {
                a.report
                    .badness()
                    .partial_cmp(&b.report.badness())
                    .unwrap_or(std::cmp::Ordering::Equal)
            })
            .expect("at least one run");
        (worst, Some(summary))
    };
    write_outputs(args, &worst, sweep.as_deref())?;
    print_verdict(&worst, sweep.as_deref());
    Ok(worst.report.exit_code)
}

fn parse_all<T>(v: &[String], f: impl Fn(&str) -> Result<T, String>) -> anyhow::Result<Vec<T>> {
    v.iter()
        .map(|s| f(s).map_err(|e| anyhow::anyhow!("{s:?}: {e}")))
        .collect()
}

/// Why the plan is too far from the start, if it is (the farthest waypoint and its distance).
fn too_far(plan: &plan::Plan, origin: &Origin, max: f64) -> Result<Option<String>, String> {
    let wps = flight::waypoints(plan, origin)?;
    let farthest = wps
        .iter()
        .map(|(seq, p)| (*seq, p.xy().norm()))
        .max_by(|a, b| a.1.total_cmp(&b.1));
    Ok(farthest.filter(|(_, d)| *d > max).map(|(seq, d)| {
        format!(
            "plan too far from the start: waypoint {seq} is {d:.0} m away (at most {max:.0} m; \
             --home LAT,LON starts the vehicle elsewhere)"
        )
    }))
}

fn refused_plan(name: &str, seed: u64, origin: &Origin, reason: &str) -> Flight {
    let kind = FailureKind::Refused;
    Flight {
        report: Report {
            mission: name.to_string(),
            seed,
            passed: false,
            failure: Some(Failure {
                kind,
                reason: reason.to_string(),
                at_s: 0.0,
            }),
            exit_code: kind.exit_code(),
            sim_time_s: 0.0,
            start: [report::round(origin.lat, 7), report::round(origin.lon, 7)],
            waypoints: Vec::new(),
            max_delay_ms: None,
            max_tilt_deg: 0.0,
            max_speed_mps: 0.0,
            failsafes: Vec::new(),
            plant: None,
        },
        trajectory: format!("{}\n", crate::trajectory::CSV_HEADER),
        wall: std::time::Duration::ZERO,
    }
}

/// One run of a sweep: its link seed and its plant corner (`None`: nominal).
#[derive(Debug, Clone, Copy)]
struct SweepRun {
    seed: u64,
    plant: Option<corners::PlantCorner>,
}

/// Flies each run, the first alone (it may solve the certificate and write its cache), the
/// rest on every available core.
fn sweep_flights(
    runs: &[SweepRun],
    fly: &(dyn Fn(&SweepRun) -> anyhow::Result<Flight> + Sync),
) -> anyhow::Result<Vec<Flight>> {
    let mut out = vec![fly(&runs[0])?];
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let rest = &runs[1..];
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..cores.min(rest.len()) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(run) = rest.get(i) else { break };
                let r = fly(run);
                results.lock().expect("no worker panicked").push((i, r));
            });
        }
    });
    let mut results = results.into_inner().expect("no worker panicked");
    results.sort_by_key(|(i, _)| *i);
    for (_, r) in results {
        out.push(r?);
    }
    Ok(out)
}

/// One run of a sweep, in its report.
#[derive(Debug, Clone, serde::Serialize)]
pub struct RunSummary {
    /// The link seed.
    pub seed: u64,
    /// The plant corner (`--plant-corners`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant: Option<corners::PlantCorner>,
    /// Whether it passed.
    pub passed: bool,
    /// Its exit code.
    pub exit_code: i32,
    /// Why it failed.
    pub reason: Option<String>,
    /// Simulated time (s).
    pub sim_time_s: f64,
    /// The largest delay measured (ms).
    pub max_delay_ms: Option<f64>,
    /// The largest tilt (deg).
    pub max_tilt_deg: f64,
}

fn summary_of(r: &Report) -> RunSummary {
    RunSummary {
        seed: r.seed,
        plant: r.plant,
        passed: r.passed,
        exit_code: r.exit_code,
        reason: r.failure.as_ref().map(|f| f.reason.clone()),
        sim_time_s: r.sim_time_s,
        max_delay_ms: r.max_delay_ms,
        max_tilt_deg: r.max_tilt_deg,
    }
}

fn write_outputs(
    args: &MissionArgs,
    worst: &Flight,
    sweep: Option<&[RunSummary]>,
) -> anyhow::Result<()> {
    for path in &args.report {
        let xml = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("xml"));
        let text = match (xml, sweep) {
            (true, None) => worst.report.to_junit(),
            (true, Some(runs)) => sweep_junit(&worst.report, runs),
            (false, None) => worst.report.to_json(),
            (false, Some(runs)) => {
                let mut s = serde_json::to_string_pretty(&serde_json::json!({
                    "runs": runs,
                    "worst": worst.report,
                }))?;
                s.push('\n');
                s
            }
        };
        write(path, &text)?;
    }
    if let Some(path) = &args.trajectory {
        write(path, &worst.trajectory)?;
    }
    Ok(())
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// A sweep as JUnit XML: one test case per seed.
fn sweep_junit(worst: &Report, runs: &[RunSummary]) -> String {
    let cases: Vec<report::JunitCase> = runs
        .iter()
        .map(|r| report::JunitCase {
            name: match r.plant {
                Some(c) => format!("seed {}, plant {}", r.seed, c.name()),
                None => format!("seed {}", r.seed),
            },
            time_s: r.sim_time_s,
            failure: r.reason.clone(),
        })
        .collect();
    report::junit(&format!("{} sweep", worst.mission), &cases)
}

fn print_verdict(worst: &Flight, sweep: Option<&[RunSummary]>) {
    let r = &worst.report;
    let reached = r.waypoints.iter().filter(|w| w.reached).count();
    let rate = if worst.wall.as_secs_f64() > 0.0 {
        r.sim_time_s / worst.wall.as_secs_f64()
    } else {
        0.0
    };
    if let Some(runs) = sweep {
        let passed = runs.iter().filter(|r| r.passed).count();
        let plant = r
            .plant
            .map(|c| format!(", plant {}", c.name()))
            .unwrap_or_default();
        println!(
            "sweep: {passed}/{} runs passed; worst is seed {}{plant}",
            runs.len(),
            r.seed
        );
    }
    match &r.failure {
        None => println!(
            "mission passed: {reached}/{} waypoints in {:.1} s simulated ({:.2} s wall, {rate:.0}x)",
            r.waypoints.len(),
            r.sim_time_s,
            worst.wall.as_secs_f64()
        ),
        Some(f) => println!(
            "mission FAILED ({:?}, exit {}): {} at {:.1} s simulated; {reached}/{} waypoints reached",
            f.kind,
            r.exit_code,
            f.reason,
            f.at_s,
            r.waypoints.len()
        ),
    }
}
