//! The integration tests, one module per area (as ripgrep groups them).

mod fixtures;
mod jpeg;
mod plugins;
mod effects;
