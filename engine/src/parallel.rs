//! Running a few dozen uneven tasks on all threads.

use std::sync::Mutex;

/// Runs `run` on every task on all of rayon's threads, the heaviest (by `weight`) first,
/// each thread taking the next task as it finishes one: the greedy longest-first order,
/// which leaves only light tasks for the end. For a frame's bands of rows, whose loads
/// differ by tens of times (hair crowds a few of them), rayon's halving of the list left
/// one core idle while the other drew the last heavy band. Which thread runs a task does
/// not change what the task does, so results stay the same on any number of threads.
pub fn heaviest_first<T: Send>(mut tasks: Vec<T>, weight: impl Fn(&T) -> usize, run: impl Fn(T) + Sync) {
    // A stable sort: tasks of the same weight keep their order.
    tasks.sort_by_key(|t| std::cmp::Reverse(weight(t)));
    let queue = Mutex::new(tasks.into_iter());
    // The lock is held only to take the next task; a task that panicked poisons nothing
    // the others need (the iterator is left as it was), so a poisoned lock is taken as is.
    let next = || queue.lock().unwrap_or_else(|e| e.into_inner()).next();
    let workers = rayon::current_num_threads().max(1);
    rayon::scope(|s| {
        for _ in 0..workers {
            s.spawn(|_| {
                while let Some(task) = next() {
                    run(task);
                }
            });
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn every_task_runs_once() {
        let ran: Vec<AtomicUsize> = (0..100).map(|_| AtomicUsize::new(0)).collect();
        heaviest_first(
            (0..100usize).collect(),
            |&i| (i * 37) % 11,
            |i| {
                ran[i].fetch_add(1, Ordering::Relaxed);
            },
        );
        assert!(ran.iter().all(|r| r.load(Ordering::Relaxed) == 1));
    }
}
