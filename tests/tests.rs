//! Integration tests of the `puzzle` front command and the closed loop.

mod formation;
mod util;
