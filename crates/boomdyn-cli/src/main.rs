//! `boomdyn`: the command-line tool. Argument parsing, progress and messages only; the work is
//! done by the `boomdyn` library.

mod analyze;
mod case;
mod control;
mod fmu;
mod inspect;
mod interrupt;
mod simulate;

use boomdyn::analysis::CylinderModel;
use boomdyn::study::sweep::Shard;
use boomdyn::study::{preset, PRESETS};
use case::{
    AnimationArgs, CaseArgs, CheckArgs, ModelArgs, OutArgs, ReportArgs, RunArgs, ScenarioArgs,
};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "boomdyn",
    version,
    about = "Flexible multibody dynamics of articulated booms"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// `boomdyn sweep STUDY.toml [--shard I/N] [--out DIR]` or `boomdyn sweep merge DIR... --out DIR`.
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct SweepArgs {
    #[command(subcommand)]
    merge: Option<SweepCommand>,
    /// Sweep file (TOML): base scenario, parameters, sampling.
    #[arg(required = true)]
    sweep: Option<PathBuf>,
    /// Run only shard I of N: the cases whose number minus 1 is congruent to I-1 modulo N
    /// (e.g. `--shard $((SLURM_ARRAY_TASK_ID+1))/N`); each shard into its own --out folder.
    #[arg(long, value_name = "I/N")]
    shard: Option<Shard>,
    /// Output folder: sweep.csv and the journal sweep.journal.csv.
    #[arg(long, default_value = "out")]
    out: PathBuf,
}

#[derive(Subcommand)]
enum SweepCommand {
    /// Join the --out folders of `boomdyn sweep --shard I/N` (every shard of one study) into the
    /// sweep.csv one unsharded run writes.
    Merge {
        /// The shards' output folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output folder for the merged sweep.csv.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum Command {
    /// Simulate one case; writes DIR/timeseries.csv, DIR/loads.csv, DIR/summary.json and
    /// DIR/report.html, and prints the design checks.
    Run {
        #[command(flatten)]
        case: CaseArgs,
        #[command(flatten)]
        animation: AnimationArgs,
        #[command(flatten)]
        checks: CheckArgs,
    },
    /// Run the flexible (full or paper) and the rigid model of one case and draw the paper's
    /// Figs. 3-6; writes DIR/report.html with the arm animated.
    Compare {
        #[command(flatten)]
        case: CaseArgs,
        #[command(flatten)]
        animation: AnimationArgs,
        #[command(flatten)]
        checks: CheckArgs,
    },
    /// Print M(z), f(z, z'), the cylinder lengths and Jacobians and the energy at one state as
    /// JSON (for independent checks of the equations).
    Eval {
        #[command(flatten)]
        source: ScenarioArgs,
        #[command(flatten)]
        model: ModelArgs,
        /// The state [z, z'] as comma-separated numbers (default: the scenario's initial state).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        state: Option<Vec<f64>>,
    },
    /// Natural modes at a static equilibrium: a table, modes.csv, modes.json, mode_shapes.png/svg
    /// and report.html.
    Modes {
        #[command(flatten)]
        case: CaseArgs,
        #[command(flatten)]
        report: ReportArgs,
        /// Boom angles of the pose (rad), comma-separated (default: the initial angles).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        pose: Option<Vec<f64>>,
        /// Cylinders locked (oil-column springs) or passive (the seed's law).
        #[arg(long, default_value = "locked")]
        cylinders: CylinderModel,
        /// Modes to print.
        #[arg(long, default_value_t = 8)]
        count: usize,
    },
    /// The first two natural frequencies over a grid of poses (theta1, theta2), in parallel.
    Map {
        #[command(flatten)]
        case: CaseArgs,
        /// Cylinders locked or passive.
        #[arg(long, default_value = "locked")]
        cylinders: CylinderModel,
        /// Range of theta1 (rad) as a:b.
        #[arg(long, default_value = "1.4:2.5", value_parser = analyze::parse_range, allow_hyphen_values = true)]
        theta1: (f64, f64),
        /// Range of theta2 (rad) as a:b.
        #[arg(long, default_value = "-0.4:1.2", value_parser = analyze::parse_range, allow_hyphen_values = true)]
        theta2: (f64, f64),
        /// Points per angle.
        #[arg(long, default_value_t = 25)]
        grid: usize,
    },
    /// Run one case with increasing modes per boom (and with --correction-modes each also with
    /// static-correction modes): frequencies, platform deviation, deflection, bending moment,
    /// wall time; a table, convergence.csv/json and convergence.png/svg.
    Convergence {
        #[command(flatten)]
        source: ScenarioArgs,
        #[command(flatten)]
        run: RunArgs,
        #[command(flatten)]
        output: OutArgs,
        /// Mode counts per boom, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "1,2,4,8,16")]
        modes: Vec<usize>,
        /// Also run every count but the largest with static-correction modes on every boom,
        /// against the largest plain count as the reference.
        #[arg(long)]
        correction_modes: bool,
    },
    /// A parameter study from a sweep file, in parallel on all cores; resumable; split into
    /// shards for a cluster with --shard I/N, joined again with `boomdyn sweep merge`.
    Sweep(SweepArgs),
    /// Vibration control of a manoeuvre: uncontrolled, ZV, ZVD and EI input shaping, and
    /// active damping, each against its rigid, ideally tracked path (default preset: luffing);
    /// writes control.csv, control.json, control_platform.png/svg and report.html.
    Control {
        #[command(flatten)]
        case: CaseArgs,
        #[command(flatten)]
        report: ReportArgs,
    },
    /// Write the case as a Co-Simulation FMU (FMI 2.0 or 3.0) for Simulink, OpenModelica,
    /// fmpy and other importers: the variables are listed in the README.
    Fmu {
        #[command(flatten)]
        source: ScenarioArgs,
        #[command(flatten)]
        model: ModelArgs,
        #[command(flatten)]
        run: RunArgs,
        /// FMI version: 2 (2.0, what every importer takes) or 3 (3.0).
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(2..=3))]
        fmi: u8,
        /// The FMU file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// List the presets.
    Presets,
    /// Print a preset as a complete, commented TOML scenario.
    Config {
        /// Preset name (see `boomdyn presets`).
        #[arg(long, default_value = "hold")]
        preset: String,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    interrupt::install();
    let result = match &cli.command {
        Command::Run {
            case,
            animation,
            checks,
        } => simulate::cmd_run(case, animation, checks),
        Command::Compare {
            case,
            animation,
            checks,
        } => simulate::cmd_compare(case, animation, checks),
        Command::Eval {
            source,
            model,
            state,
        } => inspect::cmd_eval(source, model, state.as_deref()),
        Command::Modes {
            case,
            report,
            pose,
            cylinders,
            count,
        } => analyze::cmd_modes(case, report, pose.as_deref(), *cylinders, *count),
        Command::Map {
            case,
            cylinders,
            theta1,
            theta2,
            grid,
        } => analyze::cmd_map(case, *cylinders, *theta1, *theta2, *grid),
        Command::Convergence {
            source,
            run,
            output,
            modes,
            correction_modes,
        } => analyze::cmd_convergence(source, run, &output.out, modes, *correction_modes),
        Command::Sweep(SweepArgs {
            merge: Some(SweepCommand::Merge { dirs, out }),
            ..
        }) => analyze::cmd_sweep_merge(dirs, out),
        Command::Sweep(SweepArgs {
            sweep, shard, out, ..
        }) => analyze::cmd_sweep(
            sweep.as_deref().expect("clap requires the sweep file"),
            shard.unwrap_or(Shard::WHOLE),
            out,
        ),
        Command::Control { case, report } => control::cmd_control(case, report),
        Command::Fmu {
            source,
            model,
            run,
            fmi,
            out,
        } => fmu::cmd_fmu(source, model, run, *fmi, out),
        Command::Presets => {
            for (name, description) in PRESETS {
                println!("{name:<9} {description}");
            }
            Ok(())
        }
        Command::Config { preset: name } => preset(name)
            .map(|s| print!("{}", s.to_commented_toml()))
            .map_err(Into::into),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Library errors already carry their causes in their message; print a cause only
            // when it adds something (as for file-system errors with context).
            let mut shown = e.to_string();
            eprintln!("error: {shown}");
            for cause in e.chain().skip(1) {
                let text = cause.to_string();
                if !shown.contains(&text) {
                    eprintln!("  caused by: {text}");
                    shown = text;
                }
            }
            ExitCode::FAILURE
        }
    }
}
