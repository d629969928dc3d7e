//! The integration tests, one module per area (as ripgrep groups them).

mod annotate;
mod capture;
mod cli_ptm;
mod docs;
mod effects;
mod fit;
mod fit_memory;
mod fixtures;
mod hello_example;
mod jpeg;
mod plugins;
mod ptm_files;
mod relight;
mod robustness;
mod rti;
mod safety;
mod surface;
