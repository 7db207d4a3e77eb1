//! The `[link]` section: the SITL's model of the delayed, lossy link between vehicle and bridge.
//!
//! The link has two directions, each with its own one-way delay profile and damage:
//! `state` (vehicle -> bridge) and `command` (bridge -> vehicle). The top-level keys of `[link]`
//! apply to both; `[link.state]` and `[link.command]` override them per direction:
//!
//! ```toml
//! [link]
//! seed = 1
//! delay = "walk:20..80:0.05"   # one-way, both directions
//! loss = 0.01
//! [link.command]
//! delay = "const:30"
//! ```
//!
//! Delay specs use the grammar of the `--link-delay` flag ([`parse_delay_spec`]):
//! `const:MS`, `walk:MIN_MS..MAX_MS:RATE`, `sine:MEAN_MS:AMP_MS:PERIOD_S`, `acoustic:PROC_MS`.
//! The stochastic machinery that realises a spec lives in `rov-sitl` (`rov_sitl::linkmodel`).

use super::delay_spec::{parse_delay_spec, DelaySpec};
use super::ParamsError;
use serde::{Deserialize, Serialize};

/// The two directions of the plant link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkDirectionName {
    /// Vehicle -> bridge: state samples.
    State,
    /// Bridge -> vehicle: thruster commands.
    Command,
}

impl LinkDirectionName {
    /// Both directions, state first.
    pub const BOTH: [Self; 2] = [Self::State, Self::Command];

    /// The name used in files and on the command line (`state`, `command`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::State => "state",
            Self::Command => "command",
        }
    }
}

/// The fully resolved settings of one direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkDirectionParams {
    /// One-way delay profile.
    pub delay: DelaySpec,
    /// Probability that a packet is lost, in [0, 1).
    pub loss: f64,
    /// Probability that a packet is delivered twice, in [0, 1).
    pub duplicate: f64,
    /// Probability that a packet is held back by an extra delay, uniform in (0, `reorder_ms`],
    /// so that it can arrive after later ones, in [0, 1).
    pub reorder: f64,
    /// Largest extra hold-back of a reordered packet (ms).
    pub reorder_ms: f64,
    /// Probability that a packet suffers a delay spike, in [0, 1).
    pub spike: f64,
    /// Extra delay of a spike (ms); later packets queue behind it (the link stays FIFO).
    pub spike_ms: f64,
}

impl LinkDirectionParams {
    /// Checks every value, naming fields under `prefix` (e.g. `link.state`).
    pub fn validate(&self, prefix: &str) -> Result<(), ParamsError> {
        self.validate_named(&|field| format!("{prefix}.{field}"))
    }

    /// Checks every value; `name` gives the dotted name of a field for error messages.
    fn validate_named(&self, name: &dyn Fn(&str) -> String) -> Result<(), ParamsError> {
        self.delay
            .check()
            .map_err(|r| ParamsError::invalid(name("delay"), r))?;
        for (field, p) in [
            ("loss", self.loss),
            ("duplicate", self.duplicate),
            ("reorder", self.reorder),
            ("spike", self.spike),
        ] {
            probability(&name(field), p)?;
        }
        let reorder_ms = super::non_negative(&name("reorder_ms"), self.reorder_ms)?;
        if self.reorder > 0.0 && reorder_ms == 0.0 {
            return Err(ParamsError::invalid(
                name("reorder_ms"),
                "must be > 0 when reorder > 0 (a zero hold-back reorders nothing)",
            ));
        }
        super::non_negative(&name("spike_ms"), self.spike_ms)?;
        Ok(())
    }
}

/// Checks that `p` is a probability in [0, 1), naming `field` if not.
fn probability(field: &str, p: f64) -> Result<f64, ParamsError> {
    if p.is_finite() && (0.0..1.0).contains(&p) {
        Ok(p)
    } else {
        Err(ParamsError::invalid(
            field,
            format!("must be a probability in [0, 1), got {p}"),
        ))
    }
}

/// Parses a probability in [0, 1); usable as a clap `value_parser` (e.g. `--link-loss`).
pub fn parse_probability(s: &str) -> Result<f64, String> {
    let p: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    probability("probability", p).map_err(|_| format!("must be a probability in [0, 1), got `{s}`"))
}

/// Per-direction overrides (`[link.state]`, `[link.command]`): what is absent comes from `[link]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkOverride {
    /// One-way delay profile.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub delay: Option<DelaySpec>,
    /// Loss probability.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loss: Option<f64>,
    /// Duplication probability.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub duplicate: Option<f64>,
    /// Reordering probability.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reorder: Option<f64>,
    /// Largest hold-back of a reordered packet (ms).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reorder_ms: Option<f64>,
    /// Spike probability.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spike: Option<f64>,
    /// Spike size (ms).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spike_ms: Option<f64>,
}

impl LinkOverride {
    fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

/// How the simulated link delays and damages traffic: shared settings plus per-direction
/// overrides, and the seed that makes every run repeatable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkModelParams {
    /// Seed of the link's random number generators (each direction derives its own).
    pub seed: u64,
    /// One-way delay profile of each direction.
    pub delay: DelaySpec,
    /// Loss probability, in [0, 1).
    pub loss: f64,
    /// Duplication probability, in [0, 1).
    pub duplicate: f64,
    /// Reordering probability, in [0, 1).
    pub reorder: f64,
    /// Largest extra hold-back of a reordered packet (ms).
    pub reorder_ms: f64,
    /// Spike probability per packet, in [0, 1).
    pub spike: f64,
    /// Extra delay of a spike (ms).
    pub spike_ms: f64,
    /// Overrides for vehicle -> bridge (`[link.state]`).
    #[serde(skip_serializing_if = "LinkOverride::is_empty")]
    pub state: LinkOverride,
    /// Overrides for bridge -> vehicle (`[link.command]`).
    #[serde(skip_serializing_if = "LinkOverride::is_empty")]
    pub command: LinkOverride,
}

impl Default for LinkModelParams {
    fn default() -> Self {
        Self {
            seed: 1,
            delay: DelaySpec::default(),
            loss: 0.0,
            duplicate: 0.0,
            reorder: 0.0,
            reorder_ms: 50.0,
            spike: 0.0,
            spike_ms: 0.0,
            state: LinkOverride::default(),
            command: LinkOverride::default(),
        }
    }
}

/// A command-line value that applies to one direction (`state=VALUE`, `command=VALUE`) or to
/// both (`VALUE`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Directed<T> {
    /// The direction named, or `None` for both.
    pub direction: Option<LinkDirectionName>,
    /// The value.
    pub value: T,
}

/// Splits an optional `state=` / `command=` prefix off `s` and parses the rest with `parse`.
pub fn parse_directed<T>(
    s: &str,
    parse: impl Fn(&str) -> Result<T, String>,
) -> Result<Directed<T>, String> {
    let s = s.trim();
    let (direction, rest) = match s.split_once('=') {
        Some(("state", rest)) => (Some(LinkDirectionName::State), rest),
        Some(("command", rest)) => (Some(LinkDirectionName::Command), rest),
        Some((other, _)) => {
            return Err(format!(
                "unknown link direction `{other}` in `{s}`: expected state= or command="
            ))
        }
        None => (None, s),
    };
    Ok(Directed {
        direction,
        value: parse(rest)?,
    })
}

/// `[state=|command=]SPEC` for `--link-delay`; usable as a clap `value_parser`.
pub fn parse_directed_delay(s: &str) -> Result<Directed<DelaySpec>, String> {
    parse_directed(s, parse_delay_spec)
}

/// `[state=|command=]P` for `--link-loss`; usable as a clap `value_parser`.
pub fn parse_directed_probability(s: &str) -> Result<Directed<f64>, String> {
    parse_directed(s, parse_probability)
}

impl LinkModelParams {
    /// The resolved settings of one direction: its overrides over the shared settings.
    pub fn direction(&self, dir: LinkDirectionName) -> LinkDirectionParams {
        let o = self.overrides(dir);
        LinkDirectionParams {
            delay: o.delay.unwrap_or(self.delay),
            loss: o.loss.unwrap_or(self.loss),
            duplicate: o.duplicate.unwrap_or(self.duplicate),
            reorder: o.reorder.unwrap_or(self.reorder),
            reorder_ms: o.reorder_ms.unwrap_or(self.reorder_ms),
            spike: o.spike.unwrap_or(self.spike),
            spike_ms: o.spike_ms.unwrap_or(self.spike_ms),
        }
    }

    /// The overrides of one direction.
    pub fn overrides(&self, dir: LinkDirectionName) -> &LinkOverride {
        match dir {
            LinkDirectionName::State => &self.state,
            LinkDirectionName::Command => &self.command,
        }
    }

    fn overrides_mut(&mut self, dir: LinkDirectionName) -> &mut LinkOverride {
        match dir {
            LinkDirectionName::State => &mut self.state,
            LinkDirectionName::Command => &mut self.command,
        }
    }

    /// Applies command-line settings over the file's: values for both directions first
    /// (replacing the file's per-direction overrides of that setting), then per-direction
    /// values, whatever their order on the command line. The caller validates afterwards.
    pub fn apply_cli(
        &mut self,
        seed: Option<u64>,
        delays: &[Directed<DelaySpec>],
        losses: &[Directed<f64>],
    ) {
        if let Some(seed) = seed {
            self.seed = seed;
        }
        for both in [true, false] {
            for d in delays.iter().filter(|d| d.direction.is_none() == both) {
                match d.direction {
                    None => {
                        self.delay = d.value;
                        self.state.delay = None;
                        self.command.delay = None;
                    }
                    Some(dir) => self.overrides_mut(dir).delay = Some(d.value),
                }
            }
            for l in losses.iter().filter(|l| l.direction.is_none() == both) {
                match l.direction {
                    None => {
                        self.loss = l.value;
                        self.state.loss = None;
                        self.command.loss = None;
                    }
                    Some(dir) => self.overrides_mut(dir).loss = Some(l.value),
                }
            }
        }
    }

    /// Checks both resolved directions, naming the field where the bad value was written:
    /// `link.loss` for a shared value, `link.state.loss` for an override.
    pub fn validate(&self) -> Result<(), ParamsError> {
        for dir in LinkDirectionName::BOTH {
            let o = self.overrides(dir);
            let overridden = |field: &str| match field {
                "delay" => o.delay.is_some(),
                "loss" => o.loss.is_some(),
                "duplicate" => o.duplicate.is_some(),
                "reorder" => o.reorder.is_some(),
                "reorder_ms" => o.reorder_ms.is_some(),
                "spike" => o.spike.is_some(),
                "spike_ms" => o.spike_ms.is_some(),
                _ => false,
            };
            self.direction(dir).validate_named(&|field| {
                if overridden(field) {
                    format!("link.{}.{field}", dir.as_str())
                } else {
                    format!("link.{field}")
                }
            })?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_profile_parses_and_prints_back() {
        for (text, spec) in [
            ("const:20", DelaySpec::Const { ms: 20.0 }),
            (
                "walk:20..80.5:0.05",
                DelaySpec::Walk {
                    min_ms: 20.0,
                    max_ms: 80.5,
                    rate: 0.05,
                },
            ),
            (
                "sine:100:50:10",
                DelaySpec::Sine {
                    mean_ms: 100.0,
                    amp_ms: 50.0,
                    period_s: 10.0,
                },
            ),
            ("acoustic:5", DelaySpec::Acoustic { proc_ms: 5.0 }),
        ] {
            assert_eq!(parse_delay_spec(text), Ok(spec), "{text}");
            assert_eq!(spec.to_string(), text);
        }
    }

    #[test]
    fn malformed_and_out_of_range_specs_are_rejected() {
        for bad in [
            "",
            "const",
            "const:",
            "const:x",
            "const:-1",
            "const:1:2",
            "constant:5",
            "walk:20:80:0.1",
            "walk:80..20:0.1",
            "walk:20..80:1",
            "walk:20..80:-0.1",
            "walk:-5..80:0.1",
            "sine:10:20:1",
            "sine:100:50:0",
            // Peak rate 2 pi 0.2 / 1 = 1.26 s/s: would overtake.
            "sine:300:200:1",
            "acoustic:-1",
            "acoustic:nan",
            "const:inf",
        ] {
            assert!(parse_delay_spec(bad).is_err(), "{bad} was accepted");
        }
    }

    #[test]
    fn directions_resolve_overrides_over_shared_settings() {
        let text = r#"
            seed = 7
            delay = "const:20"
            loss = 0.1
            [command]
            delay = "sine:50:10:5"
        "#;
        let p: LinkModelParams = toml::from_str(text).unwrap();
        p.validate().unwrap();
        let s = p.direction(LinkDirectionName::State);
        let c = p.direction(LinkDirectionName::Command);
        assert_eq!(s.delay, DelaySpec::Const { ms: 20.0 });
        assert_eq!(
            c.delay,
            DelaySpec::Sine {
                mean_ms: 50.0,
                amp_ms: 10.0,
                period_s: 5.0
            }
        );
        assert_eq!((s.loss, c.loss), (0.1, 0.1));
        // Serialises back to the same thing.
        let again: LinkModelParams = toml::from_str(&toml::to_string(&p).unwrap()).unwrap();
        assert_eq!(again, p);
    }

    #[test]
    fn validation_names_the_bad_field() {
        let mut p = LinkModelParams {
            loss: 1.0,
            ..Default::default()
        };
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("`link.loss`"));
        p.loss = 0.0;
        p.command.duplicate = Some(-0.1);
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("`link.command.duplicate`"), "{e}");
        p.command.duplicate = None;
        p.state.delay = Some(DelaySpec::Walk {
            min_ms: 5.0,
            max_ms: 1.0,
            rate: 0.1,
        });
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("`link.state.delay`"), "{e}");
        p.state.delay = None;
        p.reorder = 0.2;
        p.reorder_ms = 0.0;
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("reorder_ms"), "{e}");
    }

    #[test]
    fn unknown_keys_and_bad_specs_fail_to_parse() {
        assert!(toml::from_str::<LinkModelParams>("delay_ms = 3.0").is_err());
        assert!(toml::from_str::<LinkModelParams>("[state]\nlos = 0.1").is_err());
        let e = toml::from_str::<LinkModelParams>("delay = \"walk:9..1:0.1\"")
            .unwrap_err()
            .to_string();
        assert!(e.contains("MIN_MS must be <= MAX_MS"), "{e}");
    }

    #[test]
    fn directed_cli_values_apply_both_first_then_one_direction() {
        let mut p: LinkModelParams = toml::from_str("[state]\ndelay = \"const:99\"").unwrap();
        let delays = [
            parse_directed_delay("command=const:30").unwrap(),
            parse_directed_delay("const:10").unwrap(),
        ];
        let losses = [parse_directed_probability("state=0.25").unwrap()];
        p.apply_cli(Some(42), &delays, &losses);
        p.validate().unwrap();
        assert_eq!(p.seed, 42);
        let s = p.direction(LinkDirectionName::State);
        let c = p.direction(LinkDirectionName::Command);
        assert_eq!(s.delay, DelaySpec::Const { ms: 10.0 });
        assert_eq!(c.delay, DelaySpec::Const { ms: 30.0 });
        assert_eq!((s.loss, c.loss), (0.25, 0.0));
        assert!(parse_directed_delay("up=const:1").is_err());
        assert!(parse_directed_probability("1.5").is_err());
    }
}
