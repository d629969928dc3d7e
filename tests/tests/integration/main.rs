//! The integration tests, one module per area (as ripgrep groups them).

mod fit;
mod fixtures;
mod jpeg;
mod plugins;
mod effects;
mod rti;
mod cli_ptm;
mod hello_example;
mod ptm_files;
mod robustness;
