//! What each subcommand does with its arguments: [`run_cli`] turns the parsed [`Cli`] into the
//! plain options of the module that does the work (`procs`, `launch`, `bench`, `sim`, the
//! experiments) and calls it. The modules below own the subcommands that have no module of
//! their own; none of the modules they call imports the CLI.

mod common;
mod emulate;
mod experiment;
mod generate;
mod inspect;
mod plan;
mod replay;
mod simulate;

use crate::bench::{BenchOptions, BenchTransport};
use crate::cli::{BenchTransportArg, Cli, Command, ExperimentKind};
use crate::launch::RunOptions;
use crate::procs::{StatusOptions, TransportKind, WorldOptions};
use common::{observe_options, process_options, transport_kind, transport_options};
use puzzle_transport::secure::Role;
use std::io::Write;

/// Runs one parsed command; returns the exit code, having printed its output (a failure as
/// `error: …` on `err`).
pub fn run_cli(cli: Cli, out: &mut dyn Write, err: &mut dyn Write) -> i32 {
    let result = match cli.command {
        Command::Plan(a) => plan::run(&a, out),
        Command::Simulate(a) => simulate::run(&a, out, err),
        Command::Run(a) => crate::launch::cmd_run(
            &RunOptions {
                scenario: a.scenario.scenario,
                transport: transport_kind(a.transport),
                json: a.json,
                plot: a.plot,
                no_plot: a.no_plot,
                lockstep: a.lockstep,
                swarm: a.swarm,
                random_starts: a.random_starts,
                observe: observe_options(&a.observe),
                hardware: a.hardware,
            },
            out,
            err,
        ),
        Command::World(a) => crate::procs::cmd_world(
            &WorldOptions {
                process: process_options(a.process, Role::World),
                json: a.json,
                plot: a.plot,
                lockstep: a.lockstep,
                observe: observe_options(&a.observe),
                hardware: a.hardware,
            },
            out,
            err,
        ),
        Command::Coordinator(a) => {
            let p = process_options(a.process, Role::Coordinator);
            crate::procs::cmd_coordinator(&p, a.stalls.as_deref(), err)
        }
        Command::Agent(a) => crate::procs::cmd_agent(
            &process_options(a.process, Role::Agent(a.id)),
            a.id,
            a.host_name.as_deref(),
            err,
        ),
        Command::Status(a) => crate::procs::cmd_status(
            &StatusOptions {
                transport: transport_options(a.transport, Role::Observer),
                json: a.json,
                wait_s: a.wait,
            },
            out,
        ),
        Command::Clean(a) => crate::procs::cmd_clean(a.swarm.as_deref(), out),
        Command::Bridge(a) => crate::procs::cmd_bridge(
            &crate::procs::BridgeCommand {
                swarm: a.swarm,
                listen: a.zenoh.listen,
                connect: a.zenoh.connect,
                multicast: a.zenoh.multicast,
                tls: a.zenoh.tls,
                host_name: a.host_name,
                discovery_ms: a.discovery_ms,
                json: a.json,
            },
            out,
            err,
        ),
        Command::Stop(a) => crate::hardware::cmd_stop(
            &transport_options(a.transport, Role::Observer),
            std::time::Duration::from_millis(a.for_ms),
            out,
        ),
        Command::Emulate(a) => emulate::run(a, out, err),
        Command::Calibrate(a) => crate::calibrate::cmd_calibrate(
            &crate::calibrate::CalibrateOptions {
                hardware: a.hardware,
                robot: a.robot,
                hold_s: a.hold,
                brake_s: a.brake,
                levels: a.grid,
                patience_s: a.patience,
            },
            out,
            err,
        ),
        Command::Generate(a) => generate::run(&a, out),
        Command::Bench(a) => crate::bench::cmd_bench(
            &BenchOptions {
                transports: match a.transport {
                    BenchTransportArg::All => BenchTransport::ALL.to_vec(),
                    BenchTransportArg::Memory => vec![BenchTransport::Memory],
                    BenchTransportArg::Iceoryx2 => {
                        vec![BenchTransport::Process(TransportKind::Iceoryx2)]
                    }
                    BenchTransportArg::Zenoh => vec![BenchTransport::Process(TransportKind::Zenoh)],
                },
                robots: a.robots,
                round_trips: a.round_trips,
                json: a.json,
                spin_us: a.spin_us,
                agent_side: a.agent_side,
                swarm: a.swarm,
                connect: a.connect,
            },
            out,
            err,
        ),
        Command::Experiment(ExperimentKind::Gap(a)) => experiment::gap(&a, out, err),
        Command::Experiment(ExperimentKind::Formation(a)) => experiment::formation(&a, out, err),
        Command::Inspect(a) => inspect::run(&a, out),
        Command::Replay(a) => replay::run(&a, out, err),
        Command::Certs(a) => certs(a, out),
        Command::Inject(a) => inject(a, out),
    };
    match result {
        Ok(code) => code,
        Err(f) => {
            let _ = writeln!(err, "error: {}", f.message);
            f.code
        }
    }
}

/// `puzzle certs`.
fn certs(a: crate::cli::CertsArgs, out: &mut dyn Write) -> Result<i32, crate::input::Failure> {
    crate::certs::cmd_certs(
        &crate::certs::CertsOptions {
            out: a.out,
            robots: a.robots,
            hosts: a.host,
            force: a.force,
        },
        out,
    )
}

/// `puzzle inject` (hidden: the tests' intruder).
fn inject(a: crate::cli::InjectArgs, out: &mut dyn Write) -> Result<i32, crate::input::Failure> {
    crate::inject::cmd_inject(
        &crate::inject::InjectOptions {
            transport: transport_options(a.transport, Role::Observer),
            identity: a.identity,
            topic: a.topic,
            robot: a.robot,
            garbage: a.garbage,
            for_ms: a.for_ms,
        },
        out,
    )
}
