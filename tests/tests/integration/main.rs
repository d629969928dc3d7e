//! The integration tests, one module per area (as ripgrep groups them).

mod annotate;
mod cli_ptm;
mod effects;
mod fit;
mod fixtures;
mod hello_example;
mod jpeg;
mod plugins;
mod ptm_files;
mod robustness;
mod rti;
