//! rovbridge: command-line entry point. Parses the CLI, sets up tracing, loads and validates
//! parameters, binds links and hands over to the library.

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use rovbridge::link::{Link, LinkAddr, OnlyFrom};
use rovbridge::params::Params;
use rovbridge::vehicle::Vehicle;
use std::path::PathBuf;

/// MAVLink vehicle endpoint for ROVs: delayed saturated PD control with a certified domain of
/// attraction.
#[derive(Debug, Parser)]
#[command(name = "rovbridge", version)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

// Parsed once at start-up and moved into the command: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
enum Cmd {
    /// Run the vehicle endpoint between a ground station and a vehicle.
    Run(RunArgs),
    /// Run the endpoint against a simulated vehicle (rov-sitl as a child process).
    Sim(SimArgs),
    /// Certify the domain of attraction for a parameter file (both formulations available).
    Certify(rovbridge::commands::certify::CertifyArgs),
    /// Plot a flown trajectory (rov-sitl --trajectory) against the certified set, as SVG.
    Plot(rovbridge::commands::plot::PlotArgs),
    /// Export or import ArduPilot-style .parm files (NAME VALUE lines) for a params file.
    Params(rovbridge::commands::params::ParamsArgs),
    /// Set, show (fingerprint only) or clear the ground-station signing key offline.
    Signing(rovbridge::commands::signing::SigningArgs),
}

#[derive(Debug, Args)]
struct CommonArgs {
    /// Parameter file.
    #[arg(long, default_value = "params/bluerov2.toml")]
    params: PathBuf,
    /// Ground-station link (udpin:, udpout:, tcpin:, tcpout:HOST:PORT, serial:PORT:BAUD);
    /// repeatable: messages for other systems are routed between the links as ArduPilot
    /// routes them. Default: `[endpoints] gcs` of the params file, else
    /// udpout:127.0.0.1:14550.
    #[arg(long)]
    gcs: Vec<LinkAddr>,
    /// MAVLink 2 signing key file for the ground-station link (32 raw bytes or 64 hex digits),
    /// which must exist. A key set by SETUP_SIGNING is written there (a signing-off one removes
    /// it). Default: PARAMS with the extension `.signing.key`, used if it exists; without a key
    /// signing starts off (a SETUP_SIGNING from the ground station turns it on).
    #[arg(long = "signing-key", value_name = "FILE")]
    signing_key: Option<PathBuf>,
    /// The kinds of ground-station link on which SETUP_SIGNING is obeyed (comma-separated:
    /// serial, loopback, network). The key travels in the clear in it, so by default only a
    /// serial link is trusted with it, as ArduPilot trusts USB; it is never obeyed while armed.
    #[arg(
        long = "setup-signing-on",
        value_name = "KIND,...",
        value_delimiter = ',',
        default_value = "serial"
    )]
    setup_signing_on: Vec<rovbridge::commands::signing::SetupSigningOn>,
    /// Ground-station system ids allowed to change state (comma-separated); other systems may
    /// only read. Overrides SYSID_MYGCS / SYSID_ENFORCE ([security] in the params file) for this
    /// run. Default: those parameters (any system while SYSID_ENFORCE is 0).
    #[arg(long = "allow-gcs", value_name = "SYSID,...", value_delimiter = ',', value_parser = clap::value_parser!(u8).range(1..))]
    allow_gcs: Vec<u8>,
    /// Record the ground-station link to this file in pymavlink's tlog format.
    #[arg(long, value_name = "FILE")]
    tlog: Option<PathBuf>,
    /// At shutdown, write every control step's latency (state datagram's kernel arrival to its
    /// command sent, and received to sent, in ns) to this file, one step a line.
    #[arg(long = "step-log", value_name = "FILE")]
    step_log: Option<PathBuf>,
    /// What the vehicle speaks: rovbridge's plant-link contract (docs/vehicle-contract.md), or
    /// stock ArduSub 4.x, flown as its ground station through MANUAL_CONTROL (docs/vehicle-contract.md,
    /// "A stock BlueROV2").
    #[arg(long, value_enum, default_value_t = VehicleKind::Contract)]
    vehicle: VehicleKind,
    /// With --vehicle ardusub: the system id the bridge speaks as on the plant link, which must
    /// be ArduSub's SYSID_MYGCS (the bridge checks before it starts).
    #[arg(long = "gcs-sysid", default_value_t = 255, value_parser = clap::value_parser!(u8).range(1..))]
    gcs_sysid: u8,
    /// With --vehicle ardusub: the rate ArduSub's state is asked for (Hz), which is the
    /// control rate.
    #[arg(long = "control-hz", default_value_t = 50.0)]
    control_hz: f64,
}

/// The vehicle's protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum VehicleKind {
    /// The plant-link contract (ODOMETRY in, HIL_ACTUATOR_CONTROLS out).
    Contract,
    /// Stock ArduSub 4.x (a BlueROV2 in its vectored frame).
    Ardusub,
}

#[derive(Debug, Args)]
struct RunArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Vehicle (plant) link.
    #[arg(long, default_value = "udpin:127.0.0.1:14660")]
    plant: LinkAddr,
    /// The vehicle's address (HOST:PORT): plant-link datagrams from anywhere else are dropped.
    /// Default: the peer of a `udpout:` plant link, or else the first address that speaks on it
    /// (trust on first use). (Was `--vehicle HOST:PORT` before `--vehicle contract|ardusub`.)
    #[arg(long = "vehicle-addr", value_name = "HOST:PORT")]
    vehicle_addr: Option<std::net::SocketAddr>,
    #[command(flatten)]
    plant_signing: PlantSigningArgs,
}

#[derive(Debug, Args)]
struct PlantSigningArgs {
    /// MAVLink 2 signing key file for the plant link (32 raw bytes or 64 hex digits, readable
    /// by its owner only), the same as the vehicle's: every plant frame is then signed both
    /// ways, and unsigned or forged ones are refused. Default: the plant link is unsigned (only
    /// the vehicle's address is checked).
    #[arg(long = "plant-signing-key", value_name = "FILE")]
    plant_signing_key: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct SimArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Real-time speed-up of the simulator.
    #[arg(long, default_value_t = 1.0)]
    speedup: f64,
    /// Run the simulator in lockstep with the bridge (as fast as the loop goes).
    #[arg(long)]
    lockstep: bool,
    /// rov-sitl binary (default: beside this executable).
    #[arg(long)]
    sitl: Option<PathBuf>,
    /// Link delay profile passed to rov-sitl (see rov-sitl --help).
    #[arg(long = "link-delay")]
    link_delay: Vec<String>,
    /// Link loss probability passed to rov-sitl.
    #[arg(long = "link-loss")]
    link_loss: Vec<String>,
    /// Link model seed passed to rov-sitl (the first of a --repeat sweep).
    #[arg(long = "link-seed", alias = "seed")]
    link_seed: Option<u64>,
    /// A further argument for rov-sitl, as is (e.g. --sitl-arg=--no-dvl); repeatable.
    #[arg(long = "sitl-arg", value_name = "ARG", allow_hyphen_values = true)]
    sitl_arg: Vec<String>,
    /// Fly this target (X,Y,Z in m NED, YAW in degrees) with a built-in ground station on a
    /// loopback link instead of --gcs, and exit when the vehicle arrives.
    #[arg(long, value_name = "X,Y,Z,YAW_DEG")]
    demo: Option<rovbridge::demo::DemoTarget>,
    #[command(flatten)]
    mission: rovbridge::mission_run::MissionArgs,
    /// The plant key (see `run --plant-signing-key`), also given to rov-sitl.
    #[command(flatten)]
    plant_signing: PlantSigningArgs,
}

fn main() -> anyhow::Result<()> {
    rovbridge::process::init_tracing();
    let cli = Cli::parse();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    match cli.command {
        Cmd::Run(a) => rt.block_on(run(a)),
        Cmd::Sim(a) if a.mission.mission.is_some() => {
            let code = fly_mission(&a)?;
            std::process::exit(code)
        }
        Cmd::Sim(a) => rt.block_on(sim(a)),
        Cmd::Certify(a) => rovbridge::commands::certify::run(a),
        Cmd::Plot(a) => rovbridge::commands::plot::run(a),
        Cmd::Params(a) => rovbridge::commands::params::run(a),
        Cmd::Signing(a) => rovbridge::commands::signing::run(a),
    }
}

/// `rovbridge sim --mission`: flies the mission headless and returns its exit code.
fn fly_mission(a: &SimArgs) -> anyhow::Result<i32> {
    if a.demo.is_some() {
        anyhow::bail!("--mission and --demo exclude each other");
    }
    if !(a.speedup > 0.0 && a.speedup.is_finite()) {
        anyhow::bail!("--speedup must be > 0");
    }
    let setup = rovbridge::mission_run::SimSetup {
        params: a.common.params.clone(),
        lockstep: a.lockstep,
        speedup: a.speedup,
        link_delay: a.link_delay.clone(),
        link_loss: a.link_loss.clone(),
        link_seed: a.link_seed,
    };
    rovbridge::mission_run::run(&a.mission, &setup)
}

fn load(path: &PathBuf) -> anyhow::Result<Params> {
    Params::load(path).with_context(|| format!("loading {}", path.display()))
}

async fn run(a: RunArgs) -> anyhow::Result<()> {
    let shutdown = rovbridge::process::shutdown_signal();
    let params = load(&a.common.params)?;
    let vehicle = make_vehicle(params, &a.common)?;
    let mut services = services(&a.common)?;
    let gcs = open_gcs(&a.common, &services, &vehicle, None).await?;
    let mut plant = Link::open(&a.plant).await?;
    plant.only_from(
        a.vehicle_addr
            .or(plant.fixed_peer())
            .map_or(OnlyFrom::FirstHeard, OnlyFrom::Addr),
    );
    let mut plant = secure_plant(plant, &a.plant_signing)?;
    services.plant_protocol = plant_protocol(&a.common, &mut plant, &vehicle).await?;
    println!("rovbridge ready {} plant={}", ready_gcs(&gcs), plant.local);
    rovbridge::runner::run_endpoints(vehicle, gcs, plant, services, shutdown).await?;
    Ok(())
}

async fn sim(a: SimArgs) -> anyhow::Result<()> {
    let shutdown = rovbridge::process::shutdown_signal();
    if !(a.speedup > 0.0 && a.speedup.is_finite()) {
        anyhow::bail!("--speedup must be > 0");
    }
    let params = load(&a.common.params)?;
    let mut vehicle = make_vehicle(params, &a.common)?;
    let mut extra = vec!["--speedup".to_string(), a.speedup.to_string()];
    if a.common.vehicle == VehicleKind::Ardusub {
        extra.extend(["--vehicle".into(), "ardusub".into()]);
    }
    extra.extend(a.sitl_arg.iter().cloned());
    if a.lockstep {
        extra.push("--lockstep".into());
        vehicle.set_lockstep(true);
    }
    for d in &a.link_delay {
        extra.extend(["--link-delay".into(), d.clone()]);
    }
    for l in &a.link_loss {
        extra.extend(["--link-loss".into(), l.clone()]);
    }
    if let Some(s) = a.link_seed {
        extra.extend(["--link-seed".into(), s.to_string()]);
    }
    if let Some(key) = &a.plant_signing.plant_signing_key {
        extra.extend(["--signing-key".into(), key.display().to_string()]);
    }
    let sitl = a.sitl.unwrap_or_else(rovbridge::sim::default_sitl_binary);
    let (plant, mut child) = rovbridge::sim::start_sitl(&sitl, &a.common.params, &extra).await?;
    let mut plant = secure_plant(plant, &a.plant_signing)?;
    let protocol = plant_protocol(&a.common, &mut plant, &vehicle).await?;
    let (demo_gcs, demo) = match a.demo {
        Some(target) => {
            // The demo ground station and the bridge's GCS link, joined on loopback.
            let station = tokio::net::UdpSocket::bind("127.0.0.1:0").await?;
            let addr = format!("udpout:{}", station.local_addr()?).parse::<LinkAddr>()?;
            let station = Link::from_udp_socket(station, None);
            (Some(addr), Some((station, target)))
        }
        None => (None, None),
    };
    let mut services = services(&a.common)?;
    services.plant_protocol = protocol;
    // One clock per run: the bridge's is the simulated vehicle's, in real time, sped up and in
    // lockstep (see rovbridge::clock).
    services.sim_clock = if a.lockstep {
        rovbridge::clock::ClockSource::Lockstep
    } else {
        rovbridge::clock::ClockSource::Simulated(a.speedup)
    };
    let gcs = open_gcs(&a.common, &services, &vehicle, demo_gcs).await?;
    println!("rovbridge ready {} plant={}", ready_gcs(&gcs), plant.local);
    let demo_done = async {
        match demo {
            Some((station, target)) => {
                // 120 s of the vehicle's (simulated) clock.
                let r = rovbridge::demo::fly(
                    station,
                    target,
                    0.05,
                    std::time::Duration::from_secs(120),
                )
                .await
                .map(|_| ());
                Some(r)
            }
            None => std::future::pending().await,
        }
    };
    let mut demo_result = None;
    let stop = async {
        tokio::select! {
            _ = shutdown => None,
            status = child.wait() => Some(status),
            r = demo_done => {
                demo_result = r;
                None
            }
        }
    };
    let (tx, rx) = tokio::sync::oneshot::channel();
    let stop = async move {
        let r = stop.await;
        let _ = tx.send(r);
    };
    rovbridge::runner::run_endpoints(vehicle, gcs, plant, services, stop).await?;
    match rx.await.ok().flatten() {
        Some(Ok(status)) => anyhow::bail!("rov-sitl exited unexpectedly: {status}"),
        Some(Err(e)) => anyhow::bail!("rov-sitl: {e}"),
        None => {
            // Ctrl-C, SIGTERM or the end of the demo: stop the simulator the same way.
            if let Some(pid) = child.id() {
                // SAFETY: kill(2) on our own child's pid has no memory-safety preconditions.
                unsafe { libc::kill(pid as i32, libc::SIGTERM) };
            }
            if tokio::time::timeout(std::time::Duration::from_secs(5), child.wait())
                .await
                .is_err()
            {
                let _ = child.start_kill();
                let _ = child.wait().await;
            }
            eprintln!("rovbridge: stopped");
            demo_result.unwrap_or(Ok(()))
        }
    }
}

/// The translator for `--vehicle ardusub`, once the vehicle has shown that it is ArduSub and
/// takes pilot input from this bridge (refused with the reason otherwise); `None` for the
/// contract.
async fn plant_protocol(
    a: &CommonArgs,
    plant: &mut Link,
    vehicle: &Vehicle,
) -> anyhow::Result<Option<Box<dyn rovbridge::plant_protocol::PlantProtocol>>> {
    if a.vehicle == VehicleKind::Contract {
        return Ok(None);
    }
    if !(a.control_hz > 0.0 && a.control_hz <= 400.0) {
        anyhow::bail!("--control-hz must be in (0, 400]");
    }
    let found = rovbridge::ardusub::handshake::check(
        plant,
        a.gcs_sysid,
        std::time::Duration::from_secs(20),
    )
    .await
    .context("--vehicle ardusub")?;
    let params = vehicle.params();
    println!(
        "rovbridge: ArduSub takes pilot input from system {} (SYSID_MYGCS); joystick gain {}",
        a.gcs_sysid, found.gains.gain
    );
    let (d, period) = (&params.delay, 1.0 / a.control_hz);
    println!(
        "rovbridge: ArduSub's delay is estimated (docs/vehicle-contract.md): the certificate's d2 {:.3} s covers a link round trip up to {:.3} s (error bound {:.1} ms there)",
        d.d2,
        rovbridge::ardusub::delay::flyable_round_trip(d.d2, d.mu1, d.mu2, period),
        1e3 * rovbridge::ardusub::delay::error_bound(
            rovbridge::ardusub::delay::flyable_round_trip(d.d2, d.mu1, d.mu2, period),
            d.mu1,
            d.mu2,
            period
        ),
    );
    let setup = rovbridge::ardusub::AdapterSetup {
        gcs_sysid: a.gcs_sysid,
        control_hz: a.control_hz,
        gains: found.gains,
        mu: (params.delay.mu1, params.delay.mu2),
    };
    Ok(Some(Box::new(rovbridge::ardusub::ArduSubPlant::new(
        setup,
        params.model()?,
    ))))
}

/// The ground-station links: `only` (the demo's), else `--gcs`, else the params file's
/// `[endpoints]`, else udpout:127.0.0.1:14550; each opened and secured (one key for all, each
/// link trusted with SETUP_SIGNING by its own kind), a serial one reopened when it is lost.
async fn open_gcs(
    a: &CommonArgs,
    services: &rovbridge::runner::Services,
    vehicle: &Vehicle,
    only: Option<LinkAddr>,
) -> anyhow::Result<Vec<rovbridge::runner::GcsEndpoint>> {
    let addrs = match (only, &vehicle.params().endpoints) {
        (Some(addr), _) => vec![addr],
        (None, _) if !a.gcs.is_empty() => a.gcs.clone(),
        (None, Some(e)) => e.links()?,
        (None, None) => vec!["udpout:127.0.0.1:14550".parse()?],
    };
    let mut endpoints: Vec<rovbridge::runner::GcsEndpoint> = Vec::new();
    for (i, addr) in addrs.iter().enumerate() {
        let link = Link::open(addr)
            .await
            .with_context(|| format!("ground-station link {addr}"))?;
        let link = match endpoints.first() {
            None => secure_gcs(link, addr, a, services, vehicle)?,
            Some(first) => rovbridge::commands::signing::secure_another(
                link,
                &first.link,
                addr,
                &a.setup_signing_on,
                u8::try_from(i).context("too many ground-station links")?,
            ),
        };
        // A serial device can be unplugged and come back: a link loss, not the end of the run.
        let reopen = matches!(addr, LinkAddr::Serial { .. }).then(|| addr.clone());
        endpoints.push(rovbridge::runner::GcsEndpoint { link, reopen });
    }
    Ok(endpoints)
}

/// `gcs=FIRST gcs_links=A,B,...` for the ready line (where each link is bound).
fn ready_gcs(gcs: &[rovbridge::runner::GcsEndpoint]) -> String {
    let locals: Vec<&str> = gcs.iter().map(|e| e.link.local.as_str()).collect();
    format!("gcs={} gcs_links={}", locals[0], locals.join(","))
}

/// Puts the signing set-up of the command line and the vehicle's allow-list and armed state
/// on the ground-station link at `addr` (see [`rovbridge::commands::signing::secure_gcs`]).
fn secure_gcs(
    gcs: Link,
    addr: &LinkAddr,
    a: &CommonArgs,
    services: &rovbridge::runner::Services,
    vehicle: &Vehicle,
) -> anyhow::Result<Link> {
    use rovbridge::commands::signing::GcsSecurity;
    rovbridge::commands::signing::secure_gcs(
        gcs,
        GcsSecurity {
            addr,
            params: &a.params,
            key_file: a.signing_key.as_deref(),
            setup_signing_on: &a.setup_signing_on,
            allowed_gcs: services.allow_list_of(vehicle),
            armed: services.armed_of(vehicle),
        },
    )
}

/// Puts the plant key's signing on the plant link, if there is one: refuses to start on a key
/// file others may read or a replay state that cannot be read.
fn secure_plant(mut plant: Link, a: &PlantSigningArgs) -> anyhow::Result<Link> {
    use rovbridge::link::security::{plant_security, replay_file};
    let Some(file) = &a.plant_signing_key else {
        return Ok(plant);
    };
    let security = plant_security(file, Some(replay_file(file)))
        .with_context(|| format!("plant signing key {}", file.display()))?;
    security
        .restore_replay_state()
        .map_err(|e| anyhow::anyhow!("plant signing replay state {e}"))?;
    plant.secure(std::sync::Arc::new(security));
    Ok(plant)
}

/// Re-certification and saving bound to the params file, and the tlog if asked for.
fn services(a: &CommonArgs) -> anyhow::Result<rovbridge::runner::Services> {
    let mut s = rovbridge::runner::Services::for_params_file(&a.params);
    if let Some(path) = &a.tlog {
        let log = rovbridge::link::tlog::Tlog::create(path)
            .with_context(|| format!("creating tlog {}", path.display()))?;
        s.tlog = Some(log);
    }
    s.step_log = a.step_log.clone();
    Ok(s)
}

/// The vehicle for `params`, with `--allow-gcs` in force if given.
fn make_vehicle(params: Params, a: &CommonArgs) -> anyhow::Result<Vehicle> {
    let gate = rovbridge::vehicle::CertificateGate::for_params(&params, &a.params);
    let mut vehicle = Vehicle::new(params, Box::new(gate))?;
    if !a.allow_gcs.is_empty() {
        vehicle.override_allowed_gcs(Some(a.allow_gcs.iter().copied().collect()));
    }
    Ok(vehicle)
}
