//! Where a process's diagnostics go: stderr, filtered by `PUZZLE_LOG`, and zenoh's refusals
//! counted on the side.

use puzzle_transport::secure::{AclWatch, WATCHED_TARGETS};
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer, filter::Targets};

/// Logs to stderr, filtered by `PUZZLE_LOG` (`default` without it), and installs the
/// [`AclWatch`] that counts what zenoh refused: zenoh reports access-control denials at trace
/// level only, so they need a layer of their own, whatever `PUZZLE_LOG` shows.
pub fn init_logging(default: &str) {
    let filter = EnvFilter::try_from_env("PUZZLE_LOG").unwrap_or_else(|_| EnvFilter::new(default));
    let watched = WATCHED_TARGETS.iter().fold(Targets::new(), |t, &w| {
        t.with_target(w, tracing::Level::TRACE)
    });
    tracing_subscriber::registry()
        .with(
            tracing_subscriber::fmt::layer()
                .with_writer(std::io::stderr)
                .with_filter(filter),
        )
        .with(AclWatch::default().with_filter(watched))
        .init();
}
