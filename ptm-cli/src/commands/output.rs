//! Standard output, the one place where the binary writes its results. A closed pipe
//! (`ptm info F | head -c1`) ends the program quietly with status 141, as coreutils end by
//! SIGPIPE; any other failure (`> /dev/full`) is an error message and status 1. `println!`
//! would panic on both, so commands print with [`outln!`](crate::outln) and [`out!`](crate::out).

use std::io::{self, Write};

/// The status of a program ended by a closed pipe: 128 + SIGPIPE, what a shell reports for
/// `yes | head -1`.
pub const CLOSED_PIPE_STATUS: i32 = 141;

/// Writes to standard output; on failure, ends the program as described in the module doc.
pub fn write(args: std::fmt::Arguments<'_>) {
    // The lock is released before `fail`, whose exit flushes standard output once more.
    let written = io::stdout().lock().write_fmt(args);
    if let Err(e) = written {
        fail(&e);
    }
}

/// Flushes standard output at the end of a command, with the same handling of failures.
pub fn flush() {
    let flushed = io::stdout().lock().flush();
    if let Err(e) = flushed {
        fail(&e);
    }
}

fn fail(e: &io::Error) -> ! {
    if e.kind() == io::ErrorKind::BrokenPipe {
        std::process::exit(CLOSED_PIPE_STATUS);
    }
    // Not eprintln!, which would panic in turn if standard error is closed too.
    let _ = writeln!(io::stderr(), "ptm: error: cannot write to standard output: {e}");
    std::process::exit(1);
}

/// `print!` that does not panic: see [`output`](crate::commands::output).
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => { $crate::commands::output::write(format_args!($($arg)*)) };
}

/// `println!` that does not panic: see [`output`](crate::commands::output).
#[macro_export]
macro_rules! outln {
    () => { $crate::commands::output::write(format_args!("\n")) };
    ($($arg:tt)*) => { $crate::commands::output::write(format_args!("{}\n", format_args!($($arg)*))) };
}
