//! `rovbridge plot`: draws a flown trajectory against the certified set.
//!
//! Input is a trajectory CSV (one line per state sample, [`CSV_HEADER`]: time, pose eta in
//! the world frame and body velocity nu, as `rov-sitl --trajectory FILE` writes it) and the
//! target X_d the vehicle flew to. Per axis (x, y, z, yaw) the error `e = eta - X_d` (yaw
//! wrapped to (-pi, pi]) and the world-frame velocity `e_dot = (J(eta) nu)` are computed, the
//! certificate of the params file is loaded from its cache or solved ([`load_or_solve`]), and
//! two SVG files are written:
//!
//! - `phase.svg`: one panel per axis, `e_dot` against `e` (the paper's Fig. 5 style), with the
//!   certified set: for `global` the band `|e_dot| <= velocity_bound` over every `e`; for
//!   `theorem1` the ellipse `Gamma_delta = (c1 e^2 + c2 e_dot^2) / rho <= 1`; an axis without a
//!   certificate is labelled "not certified" with the reason and no set is drawn. Start and end
//!   points are marked.
//! - `time.svg`: per axis, `e(t)` and `e_dot(t)`.
//!
//! Only the SVG backend of plotters is used (no font or image libraries).

use crate::axis::Axis;
use crate::certificate::{load_or_solve, AxisCertificate, Certificate, Formulation, AXIS_NAMES};
use crate::control::Target;
use crate::model::{kinematics, wrap_angle};
use crate::params::Params;
pub use crate::trajectory::{csv_line, parse_trajectory, TrajectorySample, CSV_FIELDS, CSV_HEADER};
use anyhow::Context;
use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Stroke colour of the trajectory in `phase.svg` and of `e(t)` in `time.svg`.
pub const TRAJECTORY_COLOR: RGBColor = RGBColor(0x1f, 0x77, 0xb4);

/// Stroke colour of `e_dot(t)` in `time.svg`.
pub const VELOCITY_COLOR: RGBColor = RGBColor(0xd6, 0x27, 0x28);

/// Fill colour of the certified set.
pub const SET_COLOR: RGBColor = RGBColor(0x2c, 0xa0, 0x2c);

const START_COLOR: RGBColor = RGBColor(0x00, 0x80, 0x00);
const END_COLOR: RGBColor = RGBColor(0xcc, 0x00, 0x00);
const FONT: &str = "sans-serif";

/// The SVG spelling (`#RRGGBB`) of a colour, as plotters writes it.
pub fn svg_color(c: RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

/// Arguments of `rovbridge plot`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlotArgs {
    /// Trajectory CSV (`rov-sitl --trajectory FILE`): t,x,y,z,roll,pitch,yaw,u,v,w,p,q,r.
    #[arg(long, value_name = "FILE")]
    pub trajectory: PathBuf,
    /// The target flown to: X,Y,Z in m (NED), YAW in degrees.
    #[arg(long, value_name = "X,Y,Z,YAW_DEG", value_parser = parse_target, allow_hyphen_values = true)]
    pub target: Target,
    /// The params file whose certificate is drawn.
    #[arg(long, value_name = "FILE", default_value = "params/bluerov2.toml")]
    pub params: PathBuf,
    /// Formulation (default: the file's `[certificate].formulation`).
    #[arg(long, value_parser = parse_formulation)]
    pub formulation: Option<Formulation>,
    /// Output directory (created if missing); `phase.svg` and `time.svg` are written there.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Certificate cache directory (default: beside the params file).
    #[arg(long, value_name = "DIR")]
    pub cache_dir: Option<PathBuf>,
}

fn parse_formulation(s: &str) -> Result<Formulation, String> {
    s.parse()
}

/// Parses `X,Y,Z,YAW_DEG` (m, m, m, degrees) into a [`Target`] (yaw in radians).
pub fn parse_target(s: &str) -> Result<Target, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [x, y, z, yaw] if v.iter().all(|a| a.is_finite()) => Ok(Target {
            position: Vector3::new(x, y, z),
            yaw: wrap_angle(yaw.to_radians()),
        }),
        _ => Err("expected X,Y,Z,YAW_DEG (m, m, m, degrees)".into()),
    }
}

/// Reads a trajectory CSV file (see [`parse_trajectory`]).
pub fn read_trajectory(path: &Path) -> anyhow::Result<Vec<TrajectorySample>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading trajectory {}", path.display()))?;
    parse_trajectory(&text).with_context(|| format!("trajectory {}", path.display()))
}

/// Per-axis error histories of a trajectory against a target.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ErrorSeries {
    /// Time (s).
    pub t: Vec<f64>,
    /// e = eta - X_d on x, y, z (m) and yaw (rad, wrapped).
    pub e: [Vec<f64>; 4],
    /// e_dot: world-frame velocity (J(eta) nu) on x, y, z (m/s) and the yaw rate (rad/s).
    pub e_dot: [Vec<f64>; 4],
}

/// Computes the error and its rate along a trajectory.
pub fn error_series(samples: &[TrajectorySample], target: &Target) -> ErrorSeries {
    let mut out = ErrorSeries::default();
    for s in samples {
        let e = target.error(&s.eta);
        let eta_dot = kinematics(&s.eta) * s.nu;
        out.t.push(s.t);
        for axis in Axis::ALL {
            out.e[axis.index()].push(e[axis.index()]);
            out.e_dot[axis.index()].push(eta_dot[axis.dof()]);
        }
    }
    out
}

/// What the certificate covers on one axis, in the (e, e_dot) plane.
#[derive(Debug, Clone, PartialEq)]
pub enum CertifiedSet {
    /// `global`: every e, |e_dot| <= bound.
    Band {
        /// The velocity bound.
        bound: f64,
    },
    /// `global` without a velocity bound: the whole plane.
    Plane,
    /// `theorem1`: `(c1 e^2 + c2 e_dot^2) / rho <= 1`.
    Ellipse {
        /// Position coefficient.
        c1: f64,
        /// Velocity coefficient.
        c2: f64,
        /// Level.
        rho: f64,
    },
    /// No certificate for the axis, with the reason.
    NotCertified(String),
}

impl CertifiedSet {
    /// The set of one axis's certificate.
    pub fn of(a: &AxisCertificate) -> Self {
        if !a.certified {
            return Self::NotCertified(a.status.describe());
        }
        match a.formulation {
            Formulation::Global => match a.velocity_bound {
                Some(bound) => Self::Band { bound },
                None => Self::Plane,
            },
            Formulation::Theorem1 => match &a.theorem1 {
                Some((_, s)) => Self::Ellipse {
                    c1: s.c1,
                    c2: s.c2,
                    rho: s.rho,
                },
                None => Self::NotCertified("certified without Gamma coefficients".into()),
            },
        }
    }

    /// Whether (e, e_dot) lies in the set (never, when not certified).
    pub fn contains(&self, e: f64, e_dot: f64) -> bool {
        match self {
            Self::Band { bound } => e_dot.abs() <= *bound,
            Self::Plane => true,
            Self::Ellipse { c1, c2, rho } => (c1 * e * e + c2 * e_dot * e_dot) / rho <= 1.0,
            Self::NotCertified(_) => false,
        }
    }

    /// The legend label.
    pub fn label(&self, speed_unit: &str) -> String {
        match self {
            Self::Band { bound } => format!("global: any e, |v| <= {bound:.3} {speed_unit}"),
            Self::Plane => "global: any e, any v".into(),
            Self::Ellipse { .. } => "theorem1: Gamma_delta <= 1 (initial states)".into(),
            Self::NotCertified(why) => format!("not certified: {why}"),
        }
    }

    /// Half-widths of the set's extent in (e, e_dot), when bounded in that direction.
    fn extent(&self) -> (Option<f64>, Option<f64>) {
        match self {
            Self::Band { bound } => (None, Some(*bound)),
            Self::Ellipse { c1, c2, rho } => (Some((rho / c1).sqrt()), Some((rho / c2).sqrt())),
            _ => (None, None),
        }
    }
}

const UNITS: [(&str, &str); 4] = [("m", "m/s"), ("m", "m/s"), ("m", "m/s"), ("rad", "rad/s")];

/// What one `plot` run produced.
#[derive(Debug, Clone)]
pub struct Rendered {
    /// The files written (`phase.svg`, `time.svg`).
    pub files: Vec<PathBuf>,
    /// The error histories drawn.
    pub series: ErrorSeries,
    /// The certificate drawn.
    pub certificate: Certificate,
}

/// Reads the trajectory, loads or solves the certificate and writes `phase.svg` and
/// `time.svg` into `args.out`. Returns the files written.
pub fn plot(args: &PlotArgs) -> anyhow::Result<Vec<PathBuf>> {
    Ok(render(args)?.files)
}

/// [`plot`], also returning the error histories and the certificate.
pub fn render(args: &PlotArgs) -> anyhow::Result<Rendered> {
    let samples = read_trajectory(&args.trajectory)?;
    let series = error_series(&samples, &args.target);
    let params =
        Params::load(&args.params).with_context(|| format!("loading {}", args.params.display()))?;
    let formulation = args.formulation.unwrap_or(params.certificate.formulation);
    let dir = match &args.cache_dir {
        Some(d) => d.clone(),
        None => match args.params.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        },
    };
    let (certificate, _) = load_or_solve(&params, formulation, &dir)
        .with_context(|| format!("certifying {}", args.params.display()))?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let phase = args.out.join("phase.svg");
    draw_phase(&phase, &series, &certificate)
        .with_context(|| format!("drawing {}", phase.display()))?;
    let time = args.out.join("time.svg");
    draw_time(&time, &series).with_context(|| format!("drawing {}", time.display()))?;
    Ok(Rendered {
        files: vec![phase, time],
        series,
        certificate,
    })
}

/// Runs the subcommand: plots, then prints the files and, per axis, the set and whether the
/// start lies in it.
pub fn run(args: PlotArgs) -> anyhow::Result<()> {
    let Rendered {
        files,
        series,
        certificate: cert,
    } = render(&args)?;
    let n = series.t.len() - 1;
    println!(
        "{} samples, t = {:.2} s to {:.2} s, formulation {}",
        n + 1,
        series.t[0],
        series.t[n],
        cert.formulation
    );
    for f in &files {
        println!("wrote {}", f.display());
    }
    for (i, a) in cert.axes.iter().enumerate() {
        let set = CertifiedSet::of(a);
        let start = match set {
            CertifiedSet::NotCertified(_) => "",
            _ if set.contains(series.e[i][0], series.e_dot[i][0]) => "; start inside",
            _ => "; start OUTSIDE",
        };
        println!(
            "{:>3}: e {:+.4} -> {:+.4} {}, {}{start}",
            a.axis,
            series.e[i][0],
            series.e[i][n],
            UNITS[i].0,
            set.label(UNITS[i].1)
        );
    }
    Ok(())
}

fn range_of(values: &[f64], extra: &[f64]) -> (f64, f64) {
    let (mut lo, mut hi) = (0.0f64, 0.0f64);
    for &v in values.iter().chain(extra) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    let span = hi - lo;
    let pad = if span > 1e-12 {
        0.08 * span
    } else {
        0.5 * hi.abs().max(1e-3)
    };
    (lo - pad, hi + pad)
}

type Panel<'a> = DrawingArea<SVGBackend<'a>, Shift>;

fn draw_phase(path: &Path, s: &ErrorSeries, cert: &Certificate) -> anyhow::Result<()> {
    let sets: Vec<CertifiedSet> = (0..4)
        .map(|i| {
            cert.axes.get(i).map_or_else(
                || CertifiedSet::NotCertified("axis missing from the certificate".into()),
                CertifiedSet::of,
            )
        })
        .collect();
    draw_phase_sets(path, s, &sets, cert.formulation)
}

/// Writes `phase.svg` for given per-axis sets (x, y, z, yaw).
pub fn draw_phase_sets(
    path: &Path,
    s: &ErrorSeries,
    sets: &[CertifiedSet],
    formulation: Formulation,
) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (1400, 1000)).into_drawing_area();
    root.fill(&WHITE)?;
    let title = format!(
        "Phase plane: e_dot against e with the {formulation} certified set (start o, end ^)"
    );
    let root = root.titled(&title, (FONT, 22))?;
    for (i, panel) in root.split_evenly((2, 2)).iter().enumerate() {
        phase_panel(panel, i, s, &sets[i])?;
    }
    root.present()?;
    Ok(())
}

/// The corner of the panel with the fewest trajectory points, for the legend.
fn emptiest_corner(e: &[f64], v: &[f64], x: (f64, f64), y: (f64, f64)) -> SeriesLabelPosition {
    let mut counts = [0usize; 4];
    for (&a, &b) in e.iter().zip(v) {
        let u = (a - x.0) / (x.1 - x.0);
        let w = (b - y.0) / (y.1 - y.0);
        let top = w > 0.7;
        let bottom = w < 0.3;
        if u > 0.5 && top {
            counts[0] += 1;
        } else if u <= 0.5 && top {
            counts[1] += 1;
        } else if u > 0.5 && bottom {
            counts[2] += 1;
        } else if u <= 0.5 && bottom {
            counts[3] += 1;
        }
    }
    let best = (0..4).min_by_key(|&k| counts[k]).unwrap_or(0);
    [
        SeriesLabelPosition::UpperRight,
        SeriesLabelPosition::UpperLeft,
        SeriesLabelPosition::LowerRight,
        SeriesLabelPosition::LowerLeft,
    ][best]
        .clone()
}

fn phase_panel(panel: &Panel, i: usize, s: &ErrorSeries, set: &CertifiedSet) -> anyhow::Result<()> {
    let (eu, vu) = UNITS[i];
    let (e, v) = (&s.e[i], &s.e_dot[i]);
    let (ex, vx) = set.extent();
    let ex: Vec<f64> = ex.map_or(vec![], |a| vec![-a, a]);
    let vx: Vec<f64> = vx.map_or(vec![], |b| vec![-b, b]);
    let (x0, x1) = range_of(e, &ex);
    let (y0, y1) = range_of(v, &vx);
    let n = e.len() - 1;
    let start = match set {
        CertifiedSet::NotCertified(_) => "",
        _ if set.contains(e[0], v[0]) => " (start inside the certified set)",
        _ => " (start OUTSIDE the certified set)",
    };
    let mut chart = ChartBuilder::on(panel)
        .caption(format!("{}{start}", AXIS_NAMES[i]), (FONT, 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(format!("e [{eu}]"))
        .y_desc(format!("e_dot [{vu}]"))
        .light_line_style(WHITE.mix(0.0))
        .draw()?;
    let fill = SET_COLOR.mix(0.22).filled();
    let label = set.label(vu);
    match set {
        CertifiedSet::Band { bound } => {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x0, -bound), (x1, *bound)],
                    fill,
                )))?
                .label(label)
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 18, y + 6)], fill));
        }
        CertifiedSet::Plane => {
            chart
                .draw_series(std::iter::once(Rectangle::new([(x0, y0), (x1, y1)], fill)))?
                .label(label)
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 18, y + 6)], fill));
        }
        CertifiedSet::Ellipse { c1, c2, rho } => {
            let (a, b) = ((rho / c1).sqrt(), (rho / c2).sqrt());
            let pts: Vec<(f64, f64)> = (0..180)
                .map(|k| {
                    let th = std::f64::consts::TAU * k as f64 / 180.0;
                    (a * th.cos(), b * th.sin())
                })
                .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(pts, fill)))?
                .label(label)
                .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 18, y + 6)], fill));
        }
        CertifiedSet::NotCertified(_) => {
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                .label(label)
                .legend(|(x, y)| Cross::new((x + 9, y), 6, BLACK.stroke_width(2)));
        }
    }
    chart
        .draw_series(LineSeries::new(
            e.iter().copied().zip(v.iter().copied()),
            TRAJECTORY_COLOR.stroke_width(2),
        ))?
        .label("trajectory")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], TRAJECTORY_COLOR));
    chart
        .draw_series(std::iter::once(Circle::new(
            (e[0], v[0]),
            6,
            START_COLOR.filled(),
        )))?
        .label("start")
        .legend(|(x, y)| Circle::new((x + 9, y), 5, START_COLOR.filled()));
    chart
        .draw_series(std::iter::once(TriangleMarker::new(
            (e[n], v[n]),
            8,
            END_COLOR.filled(),
        )))?
        .label("end")
        .legend(|(x, y)| TriangleMarker::new((x + 9, y), 6, END_COLOR.filled()));
    chart
        .configure_series_labels()
        .position(emptiest_corner(e, v, (x0, x1), (y0, y1)))
        .background_style(WHITE.mix(0.7))
        .border_style(BLACK)
        .label_font((FONT, 13))
        .draw()?;
    Ok(())
}

fn draw_time(path: &Path, s: &ErrorSeries) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (1400, 1300)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(
        "Time histories: error e(t) and its rate e_dot(t)",
        (FONT, 22),
    )?;
    let panels = root.split_evenly((4, 2));
    let (t0, t1) = (s.t[0], s.t[s.t.len() - 1]);
    let t1 = if t1 > t0 { t1 } else { t0 + 1.0 };
    for i in 0..4 {
        let (eu, vu) = UNITS[i];
        for (col, (data, color, what, unit)) in [
            (&s.e[i], TRAJECTORY_COLOR, "e", eu),
            (&s.e_dot[i], VELOCITY_COLOR, "e_dot", vu),
        ]
        .into_iter()
        .enumerate()
        {
            let (y0, y1) = range_of(data, &[]);
            let mut chart = ChartBuilder::on(&panels[2 * i + col])
                .caption(format!("{} {what}(t)", AXIS_NAMES[i]), (FONT, 16))
                .margin(10)
                .x_label_area_size(36)
                .y_label_area_size(70)
                .build_cartesian_2d(t0..t1, y0..y1)?;
            chart
                .configure_mesh()
                .x_desc("t [s]")
                .y_desc(format!("{what} [{unit}]"))
                .light_line_style(WHITE.mix(0.0))
                .draw()?;
            chart.draw_series(LineSeries::new(
                s.t.iter().copied().zip(data.iter().copied()),
                color.stroke_width(2),
            ))?;
        }
    }
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_parses_degrees_and_rejects_garbage() {
        let t = parse_target("1, -2,3,90").unwrap();
        assert_eq!(t.position, Vector3::new(1.0, -2.0, 3.0));
        assert!((t.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(parse_target("1,2,3").is_err());
        assert!(parse_target("1,2,3,x").is_err());
    }

    #[test]
    fn an_ellipse_is_drawn_as_a_polygon_with_its_label() {
        let mut s = ErrorSeries::default();
        for k in 0..50 {
            let t = k as f64 * 0.1;
            s.t.push(t);
            for i in 0..4 {
                s.e[i].push(0.01 * (-t).exp());
                s.e_dot[i].push(-0.01 * (-t).exp());
            }
        }
        let sets = vec![
            CertifiedSet::Ellipse {
                c1: 60.0,
                c2: 10.0,
                rho: 0.017,
            },
            CertifiedSet::Band { bound: 0.5 },
            CertifiedSet::Plane,
            CertifiedSet::NotCertified("LMIs infeasible".into()),
        ];
        let dir = std::env::temp_dir().join(format!("rovbridge-plot-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("phase.svg");
        draw_phase_sets(&path, &s, &sets, Formulation::Theorem1).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        assert!(svg.contains("<polygon"));
        assert!(svg.contains("theorem1: Gamma_delta &lt;= 1"));
        assert!(svg.contains("global: any e, |v| &lt;= 0.500 m/s"));
        assert!(svg.contains("global: any e, any v"));
        assert!(svg.contains("not certified: LMIs infeasible"));
        assert!(svg.contains("x (start inside the certified set)"));
    }

    #[test]
    fn sets_contain_what_they_certify() {
        let band = CertifiedSet::Band { bound: 2.0 };
        assert!(band.contains(1e6, -2.0) && !band.contains(0.0, 2.1));
        let ell = CertifiedSet::Ellipse {
            c1: 4.0,
            c2: 1.0,
            rho: 1.0,
        };
        assert!(ell.contains(0.5, 0.0) && !ell.contains(0.5, 0.1));
        assert!(!CertifiedSet::NotCertified("x".into()).contains(0.0, 0.0));
        assert!(band.label("m/s").starts_with("global: any e, |v| <= 2.000"));
    }
}
