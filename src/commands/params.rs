//! `rovbridge params export FILE.parm` / `import FILE.parm`: ArduPilot-style parameter files
//! (`NAME VALUE` lines, `#` comments) for the parameters a ground station sees, read from and
//! written back into the TOML parameter file (comments and layout kept).
//!
//! An import is validated as a whole; if it changes what the certificate depends on, the new
//! controller is certified first and the file is left alone when it is not certifiable.

use crate::certificate::cache_key;
use crate::params::Params;
use crate::registry;
use crate::vehicle::{cache_dir, CertificateGate};
use anyhow::{bail, Context};
use std::path::PathBuf;

/// Arguments of `rovbridge params`.
#[derive(Debug, Clone, clap::Args)]
pub struct ParamsArgs {
    /// What to do.
    #[command(subcommand)]
    pub action: ParamsAction,
    /// The TOML parameter file.
    #[arg(long, global = true, default_value = "params/bluerov2.toml")]
    pub params: PathBuf,
}

/// `params` subcommands.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum ParamsAction {
    /// Write every MAVLink parameter as `NAME VALUE` lines (`-` for stdout).
    Export {
        /// The .parm file to write.
        file: PathBuf,
    },
    /// Read `NAME VALUE` lines and write the changed values into the TOML file.
    Import {
        /// The .parm file to read.
        file: PathBuf,
        /// Write even if the new controller cannot be certified (targets will be refused).
        #[arg(long)]
        no_certify: bool,
    },
}

/// Runs the subcommand.
pub fn run(args: ParamsArgs) -> anyhow::Result<()> {
    let params =
        Params::load(&args.params).with_context(|| format!("loading {}", args.params.display()))?;
    match args.action {
        ParamsAction::Export { file } => {
            let text = registry::export_parm(&params);
            if file.as_os_str() == "-" {
                print!("{text}");
            } else {
                std::fs::write(&file, text)
                    .with_context(|| format!("writing {}", file.display()))?;
                eprintln!(
                    "wrote {} parameters to {}",
                    registry::table().len(),
                    file.display()
                );
            }
            Ok(())
        }
        ParamsAction::Import { file, no_certify } => {
            let text = std::fs::read_to_string(&file)
                .with_context(|| format!("reading {}", file.display()))?;
            let values = registry::parse_parm(&text).with_context(|| file.display().to_string())?;
            let new = registry::apply_all(&params, &values)
                .with_context(|| format!("importing {}", file.display()))?;
            let f = params.certificate.formulation;
            let recertify = cache_key(&new, f).ok() != cache_key(&params, f).ok();
            if recertify && !no_certify {
                if let Err(why) = CertificateGate::solve(&new, &cache_dir(&args.params)) {
                    bail!("not imported: the new controller is uncertifiable: {why}");
                }
            }
            let changed = crate::runner::save(&args.params, &new).map_err(anyhow::Error::msg)?;
            if changed.is_empty() {
                eprintln!("{}: already up to date", args.params.display());
            } else {
                eprintln!("{}: set {}", args.params.display(), changed.join(", "));
            }
            Ok(())
        }
    }
}
