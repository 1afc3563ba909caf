//! Run the cells of a map on a rayon pool with a progress bar; a cancel flag (set on Ctrl-C) is
//! checked before each cell, so an interrupted sweep returns the cells it finished.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

/// The results of a sweep in cell order, `None` for cells skipped after a cancel.
#[derive(Debug)]
pub struct Swept<T> {
    pub cells: Vec<Option<T>>,
    pub cancelled: bool,
}

impl<T> Swept<T> {
    pub fn done(&self) -> usize {
        self.cells.iter().filter(|c| c.is_some()).count()
    }
}

/// A rayon pool of `threads` workers (0: one per core).
pub fn pool(threads: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("cannot start the worker threads")
}

/// Evaluate `f` on cells `0..n` in parallel on `pool`, in order. `progress` shows a bar on a
/// terminal (hidden otherwise).
pub fn sweep<T: Send>(
    pool: &rayon::ThreadPool,
    n: usize,
    label: &str,
    progress: bool,
    cancel: &AtomicBool,
    f: impl Fn(usize) -> T + Sync,
) -> Swept<T> {
    let bar = if progress {
        ProgressBar::new(n as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{msg:>12} [{bar:40}] {pos}/{len} cells, {elapsed} (eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_message(label.to_string());
    let cells: Vec<Option<T>> = pool.install(|| {
        (0..n)
            .into_par_iter()
            .map(|i| {
                if cancel.load(Ordering::Relaxed) {
                    return None;
                }
                let r = f(i);
                bar.inc(1);
                Some(r)
            })
            .collect()
    });
    let cancelled = cells.iter().any(|c| c.is_none());
    if cancelled {
        bar.abandon_with_message(format!("{label} (interrupted)"));
    } else {
        bar.finish();
    }
    Swept { cells, cancelled }
}

/// A flag set when the process receives Ctrl-C (SIGINT), from a watcher thread.
pub fn ctrl_c_flag() -> Result<Arc<AtomicBool>> {
    let flag = Arc::new(AtomicBool::new(false));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_io()
        .build()
        .context("cannot start the Ctrl-C watcher")?;
    let f = flag.clone();
    std::thread::Builder::new()
        .name("ctrl-c".into())
        .spawn(move || {
            rt.block_on(async {
                if tokio::signal::ctrl_c().await.is_ok() {
                    f.store(true, Ordering::Relaxed);
                    tracing::warn!(
                        "Ctrl-C: finishing the cells under way, then writing what is done"
                    );
                }
            })
        })
        .context("cannot start the Ctrl-C watcher")?;
    Ok(flag)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_are_in_cell_order_whatever_the_threads() {
        let cancel = AtomicBool::new(false);
        let p = pool(2).unwrap();
        let s = sweep(&p, 1000, "t", false, &cancel, |i| i * i);
        assert!(!s.cancelled);
        assert_eq!(s.cells, (0..1000).map(|i| Some(i * i)).collect::<Vec<_>>());
    }

    #[test]
    fn a_cancelled_sweep_keeps_the_finished_cells() {
        let cancel = AtomicBool::new(false);
        let p = pool(1).unwrap();
        let s = sweep(&p, 100, "t", false, &cancel, |i| {
            if i == 9 {
                cancel.store(true, Ordering::Relaxed);
            }
            i
        });
        assert!(s.cancelled);
        assert_eq!(
            s.done(),
            10,
            "one worker: cells 0..=9 ran, then the flag stopped it"
        );
        assert!(s.cells[..10].iter().all(Option::is_some));
    }
}
