//! What watches a run besides its summary: a recording (`--record FILE.mcap`) and a live view
//! (`--view [PORT]`), both [`Tap`]s of the loop that sees every message (`simulate`'s closed
//! loop, or the world process). A leaf over [`crate::record`] and [`crate::view`].

use crate::input::Failure;
use crate::record::{Recorder, RecordingInfo, writer::Written};
use crate::view::View;
use puzzle_shared::Scenario;
use puzzle_transport::wire::{Header, Message};
use puzzle_world_process::Tap;
use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;

/// Where a run's messages go besides the run.
#[derive(Debug, Clone, Default)]
pub struct ObserveOptions {
    /// The MCAP file to record to.
    pub record: Option<PathBuf>,
    /// The address to serve the live view on.
    pub view: Option<SocketAddr>,
}

/// The recorder and the live view of a run (either may be absent).
pub struct Observers {
    recorder: Option<Recorder>,
    view: Option<View>,
}

impl Observers {
    /// Creates the recording and starts the view (saying where on `err`).
    pub fn start(
        o: &ObserveOptions,
        s: &Scenario,
        info: RecordingInfo,
        err: &mut dyn Write,
    ) -> Result<Self, Failure> {
        let recorder = match &o.record {
            Some(p) => Some(Recorder::create(p, s, info)?),
            None => None,
        };
        let view = match o.view {
            Some(addr) => {
                let v = View::start(addr, s)?;
                let _ = writeln!(
                    err,
                    "live view on ws://{} (Foxglove: open a connection, Foxglove WebSocket)",
                    v.addr
                );
                Some(v)
            }
            None => None,
        };
        Ok(Self { recorder, view })
    }

    /// The tap to hand the loop (None when nothing watches: the world then listens to no more
    /// than it needs).
    pub fn tap(&mut self) -> Option<&mut dyn Tap> {
        if self.recorder.is_some() || self.view.is_some() {
            Some(self)
        } else {
            None
        }
    }

    /// Stops the view and closes the recording with the run's summary (JSON), saying on `err`
    /// (after `who`) what the recording holds.
    pub fn finish(self, summary: String, err: &mut dyn Write, who: &str) -> Result<(), Failure> {
        drop(self.view);
        if let Some(r) = self.recorder {
            let path = r.path().display().to_string();
            let Written { messages, bytes } = r.finish(summary)?;
            let _ = writeln!(
                err,
                "{who}recorded {messages} messages ({bytes} bytes) to {path}"
            );
        }
        Ok(())
    }
}

impl Tap for Observers {
    fn message(&mut self, header: Header, msg: Message) {
        match (self.recorder.as_mut(), self.view.as_mut()) {
            (Some(r), Some(v)) => {
                v.message(header, msg.clone());
                r.message(header, msg);
            }
            (Some(r), None) => r.message(header, msg),
            (None, Some(v)) => v.message(header, msg),
            (None, None) => {}
        }
    }
}

impl ObserveOptions {
    /// Refuses a `--record` path that cannot be a recording, before anything runs.
    pub fn check(&self) -> Result<(), Failure> {
        self.record.as_deref().map_or(Ok(()), check_record_path)
    }
}

/// Checks a `--record` path before anything runs: a `.mcap` name in a directory that exists.
pub fn check_record_path(p: &std::path::Path) -> Result<(), Failure> {
    if p.extension().is_none_or(|e| e != "mcap") {
        return Err(Failure::bad_input(format!(
            "{}: --record: the file name must end in .mcap",
            p.display()
        )));
    }
    let dir = p.parent().filter(|d| !d.as_os_str().is_empty());
    if dir.is_some_and(|d| !d.is_dir()) {
        return Err(Failure::bad_input(format!(
            "{}: --record: no such directory",
            p.display()
        )));
    }
    Ok(())
}
