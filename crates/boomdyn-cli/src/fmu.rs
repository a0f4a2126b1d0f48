//! `boomdyn fmu`: a scenario as a Co-Simulation FMU (FMI 2.0 or 3.0). The archive holds
//! `modelDescription.xml` (from `boomdyn_fmu::description`), the shared library of the
//! `boomdyn-fmu` crate named after the model identifier, and the scenario as
//! `resources/scenario.toml`. The library is the one cargo builds beside this executable.

use crate::case::{load, ModelArgs, RunArgs, ScenarioArgs};
use anyhow::{bail, Context, Result};
use boomdyn::study::plant::Plant;
use boomdyn_fmu::description::{self, FmiVersion, Header};
use boomdyn_fmu::instance::{variables_of, SCENARIO_FILE};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The shared library as cargo names it.
const LIBRARY: &str = "libboomdyn_fmu.so";

/// The FMU's shared library: beside this executable (`target/release` after
/// `cargo build --release --workspace`), or in `BOOMDYN_FMU_LIBRARY`.
fn library() -> Result<PathBuf> {
    if let Some(path) = std::env::var_os("BOOMDYN_FMU_LIBRARY") {
        let path = PathBuf::from(path);
        if !path.is_file() {
            bail!("BOOMDYN_FMU_LIBRARY = {}: no such file", path.display());
        }
        return Ok(path);
    }
    let exe = std::env::current_exe().context("cannot locate the boomdyn executable")?;
    let dir = exe.parent().unwrap_or(Path::new("."));
    let path = dir.join(LIBRARY);
    if !path.is_file() {
        bail!(
            "the FMU library {} is missing: build it with `cargo build --release --workspace` \
             (it is the cdylib of crates/boomdyn-fmu, written beside the boomdyn executable)",
            path.display()
        );
    }
    Ok(path)
}

/// The model identifier of a scenario named `name`: `boomdyn_` and the name with every
/// character that is not a letter, digit or underscore replaced by `_` (a C identifier and a
/// file name).
fn model_identifier(name: &str) -> String {
    let tail: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if tail.is_empty() {
        "boomdyn".into()
    } else {
        format!("boomdyn_{tail}")
    }
}

/// Write the FMU of the scenario of `source` (with the overrides) to `out`.
pub fn cmd_fmu(
    source: &ScenarioArgs,
    model: &ModelArgs,
    run: &RunArgs,
    fmi: u8,
    out: &Path,
) -> Result<()> {
    let version = match fmi {
        2 => FmiVersion::Fmi2,
        3 => FmiVersion::Fmi3,
        v => bail!("--fmi {v}: expected 2 or 3"),
    };
    // The archive's binary folders are those of Linux on x86-64: a library built for another
    // platform would be packaged under the wrong name.
    if !cfg!(all(target_os = "linux", target_arch = "x86_64")) {
        bail!(
            "boomdyn fmu packages Linux x86-64 binaries only (binaries/linux64, binaries/x86_64-linux): this build is for {} {}",
            std::env::consts::OS,
            std::env::consts::ARCH
        );
    }
    let (scenario, origin) = load(source, Some(model), Some(run), "hold")?;
    let mut plant = Plant::new(&scenario, &origin)?;
    let toml = scenario.to_toml()?;
    let variables = variables_of(&scenario, &mut plant);
    let token = description::token(&toml, &variables);
    let identifier = model_identifier(&scenario.name);
    let name = if scenario.name.is_empty() {
        "boomdyn".to_string()
    } else {
        format!("boomdyn {}", scenario.name)
    };
    let about = if scenario.description.is_empty() {
        "Flexible articulated boom with its cylinders (boomdyn)".to_string()
    } else {
        scenario.description.clone()
    };
    let header = Header {
        model_name: &name,
        model_identifier: &identifier,
        description: &about,
        token: &token,
        stop_time: scenario.time.t_end,
        step_size: scenario.time.dt_out,
        tolerance: scenario.solver.rtol,
    };
    let xml = description::model_description(version, &header, &variables);
    let library = library()?;
    let binary = std::fs::read(&library)
        .with_context(|| format!("cannot read the FMU library {}", library.display()))?;

    let part = out.with_extension("fmu.part");
    let file = std::fs::File::create(&part)
        .with_context(|| format!("cannot create {}", part.display()))?;
    let mut zip = zip::ZipWriter::new(file);
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let executable = options.unix_permissions(0o755);
    let entries: [(String, &[u8], _); 3] = [
        ("modelDescription.xml".into(), xml.as_bytes(), options),
        (
            format!("{}/{identifier}.so", version.binary_folder()),
            &binary,
            executable,
        ),
        (
            format!("resources/{SCENARIO_FILE}"),
            toml.as_bytes(),
            options,
        ),
    ];
    let written: Result<()> = (|| {
        for (name, bytes, options) in entries {
            zip.start_file(name.as_str(), options)?;
            zip.write_all(bytes)?;
        }
        zip.finish()?;
        Ok(())
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&part);
        return Err(e.context(format!("cannot write {}", part.display())));
    }
    std::fs::rename(&part, out)
        .with_context(|| format!("cannot move {} to {}", part.display(), out.display()))?;
    let inputs = variables
        .iter()
        .filter(|v| matches!(v.role, description::Role::Input(..)))
        .count();
    let outputs = variables
        .iter()
        .filter(|v| matches!(v.role, description::Role::Output(..)))
        .count();
    println!(
        "wrote {} (FMI {}.0 Co-Simulation, model identifier {identifier}: {inputs} inputs, {outputs} outputs, {} parameters; solver {})",
        out.display(),
        fmi,
        variables.len() - inputs - outputs - 1,
        plant.method()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::model_identifier;

    #[test]
    fn the_model_identifier_is_a_c_identifier() {
        assert_eq!(model_identifier("luffing"), "boomdyn_luffing");
        assert_eq!(model_identifier("my arm-2.0"), "boomdyn_my_arm_2_0");
        assert_eq!(model_identifier(""), "boomdyn");
    }
}
