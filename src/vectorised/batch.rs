//! The one batch driver every vectorised function runs through: contiguous row-major inputs in,
//! contiguous outputs out, one per-configuration kernel, rayon over large batches, and the first
//! failing batch index (the lowest, deterministically) reported with the error.

use std::mem::MaybeUninit;

use rayon::prelude::*;

use super::kernel::{Chunk, ChunkInputs, Input, Kernel, Values};
use super::pool::current_pool;
use crate::error::{Error, Result};
use crate::memory::try_filled;

/// Configurations handled by one task. Large enough that rayon's overhead is negligible against
/// even the cheapest kernel (~20 ns per configuration), small enough to balance two cores.
const CHUNK: usize = 2048;

/// One output's values for the whole batch, in its own type.
#[derive(Debug, Clone, PartialEq)]
pub enum Buffer {
    Real(Vec<f64>),
    Flag(Vec<bool>),
}

/// One chunk's rows of a kept output, in memory that may not be initialised yet: the worker
/// that takes the chunk zero-fills it first (`fresh`), so a new buffer has no serial
/// zero-filling pass and each page is first touched by the thread that writes it. The caller's
/// `out=` memory is initialised already.
struct Rows<'b, T> {
    memory: &'b mut [MaybeUninit<T>],
    fresh: bool,
}

impl<'b, T: Zeroable> Rows<'b, T> {
    /// The rows, zero-filled if fresh.
    fn initialise(self) -> &'b mut [T] {
        let length = self.memory.len();
        let pointer = self.memory.as_mut_ptr() as *mut T;
        // SAFETY: `pointer..pointer + length` is this chunk's part of the buffer, borrowed
        // mutably for 'b; all-zero bytes are a valid `T` (`Zeroable`), so after the fill (or
        // for memory that holds `T`s already, `fresh == false`) every element is initialised
        // and the slice may be viewed as `[T]`.
        unsafe {
            if self.fresh {
                std::ptr::write_bytes(pointer, 0, length);
            }
            std::slice::from_raw_parts_mut(pointer, length)
        }
    }
}

/// A chunk's rows of every kept real and flag output.
type ChunkSlices<'b> = (usize, Vec<Rows<'b, f64>>, Vec<Rows<'b, bool>>);

/// Split `buffer` into one slice per chunk of `CHUNK` configurations (`size` values each).
fn split_chunks<T>(buffer: &mut [T], size: usize, n: usize) -> Vec<&mut [T]> {
    let mut rest = buffer;
    let mut slices = Vec::with_capacity(n.div_ceil(CHUNK));
    let mut start = 0;
    while start < n {
        let rows = CHUNK.min(n - start);
        let (head, tail) = rest.split_at_mut(rows * size);
        slices.push(head);
        rest = tail;
        start += rows;
    }
    slices
}

/// The slices of one chunk in slot order: a kept output's from the batch's buffer, the others'
/// from the chunk's own `sinks`.
fn interleave<'s, T>(
    kinds: &[(usize, bool)],
    kept: Vec<&'s mut [T]>,
    sinks: &'s mut [Vec<T>],
) -> Vec<&'s mut [T]> {
    let (mut kept, mut sinks) = (kept.into_iter(), sinks.iter_mut());
    kinds
        .iter()
        .map(|&(_, wanted)| {
            if wanted {
                kept.next().expect("one slice per kept output")
            } else {
                sinks
                    .next()
                    .expect("one sink per output not kept")
                    .as_mut_slice()
            }
        })
        .collect()
}

/// A real output's memory: the driver's own (initialised by the workers), or the caller's
/// (`out=`).
enum Storage<'d> {
    Owned(Vec<MaybeUninit<f64>>),
    Into(&'d mut [f64]),
}

impl Storage<'_> {
    /// The memory, and whether it is fresh (not yet initialised).
    fn memory(&mut self) -> (&mut [MaybeUninit<f64>], bool) {
        match self {
            Storage::Owned(values) => (values, true),
            // SAFETY: the same layout; only initialised values are ever written through it
            // (`Rows::initialise` with `fresh == false` writes nothing).
            Storage::Into(memory) => (
                unsafe {
                    std::slice::from_raw_parts_mut(
                        memory.as_mut_ptr() as *mut MaybeUninit<f64>,
                        memory.len(),
                    )
                },
                false,
            ),
        }
    }
}

/// A buffer every element of which has been initialised, as the values it holds.
fn assume_initialised<T: Zeroable>(buffer: Vec<MaybeUninit<T>>) -> Vec<T> {
    let mut buffer = std::mem::ManuallyDrop::new(buffer);
    let (pointer, length, capacity) = (buffer.as_mut_ptr(), buffer.len(), buffer.capacity());
    // SAFETY: called once every chunk has been processed, each of which initialised its rows;
    // `MaybeUninit<T>` has `T`'s layout, so the allocation is freed with the layout it has.
    unsafe { Vec::from_raw_parts(pointer as *mut T, length, capacity) }
}

/// Values whose all-zero bit pattern is a valid value (0.0, `false`), with no drop glue.
pub trait Zeroable: Copy {}
impl Zeroable for f64 {}
impl Zeroable for bool {}

/// A buffer of `len` values not yet initialised, or [`Error::OutOfMemory`] (never an abort):
/// no serial zero-filling pass here (a `calloc` zero-fills memory it reuses), the workers
/// initialise their own chunks ([`Rows::initialise`]).
fn try_uninit<T: Zeroable>(len: usize) -> Result<Vec<MaybeUninit<T>>> {
    let bytes = len.saturating_mul(std::mem::size_of::<T>());
    let mut buffer = Vec::new();
    buffer
        .try_reserve_exact(len)
        .map_err(|_| Error::OutOfMemory { bytes })?;
    // SAFETY: `MaybeUninit` needs no initialisation; the capacity is at least `len`.
    unsafe { buffer.set_len(len) };
    if len > 0 {
        prefer_huge_pages(buffer.as_mut_ptr() as *mut u8, bytes);
    }
    Ok(buffer)
}

/// Ask the kernel to back the 2 MiB-aligned interior of a large, not yet touched allocation with
/// transparent huge pages: the first writes then fault 512 times less often, which is most of
/// the cost of filling fresh output memory and what serialises the workers' first touches.
/// Only advice: ignored where huge pages are off or unavailable.
#[cfg(target_os = "linux")]
fn prefer_huge_pages(pointer: *mut u8, bytes: usize) {
    const HUGE: usize = 2 << 20;
    let start = (pointer as usize).next_multiple_of(HUGE);
    let end = (pointer as usize + bytes) / HUGE * HUGE;
    if end > start {
        // SAFETY: [start, end) lies inside the allocation just made; MADV_HUGEPAGE changes
        // neither its contents nor its mapping, only how later faults are served.
        unsafe {
            libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn prefer_huge_pages(_: *mut u8, _: usize) {}

/// Run `kernel` over `n` configurations. Returns one buffer per output (`n * size` values,
/// row-major). The error of the lowest failing configuration wins, tagged with its flat index.
#[cfg(test)]
pub fn run_batch<K: Kernel>(kernel: &K, n: usize, inputs: &[Input<'_>]) -> Result<Vec<Vec<f64>>> {
    let buffers = run_batch_checked(kernel, &[n], inputs, None, &mut || true)?;
    // Tests compare numbers: flags as 0.0 / 1.0.
    Ok(buffers
        .into_iter()
        .map(|buffer| match buffer {
            Buffer::Real(values) => values,
            Buffer::Flag(flags) => flags.into_iter().map(|f| f64::from(u8::from(f))).collect(),
        })
        .collect())
}

/// [`run_batch_into`] into new memory only (the tests' entry).
#[cfg(test)]
pub fn run_batch_checked<K: Kernel>(
    kernel: &K,
    batch: &[usize],
    inputs: &[Input<'_>],
    wanted: Option<&[bool]>,
    keep_going: &mut dyn FnMut() -> bool,
) -> Result<Vec<Buffer>> {
    run_batch_into(kernel, batch, inputs, wanted, Vec::new(), keep_going)
}

/// Run `kernel` over the configurations of `batch` (row-major), asking `keep_going` between
/// groups of chunks (about every 50 ms of work) whether to continue; a `false` stops the batch
/// with [`Error::Interrupted`]. The binding layer checks for Ctrl-C there. Returns one buffer
/// per output; the error of the lowest failing configuration wins, tagged with its flat index.
///
/// `wanted` (one flag per declared output, `None` for all) leaves the outputs not wanted out of
/// the result (an empty buffer): the kernel still writes them, into one row of scratch, so a
/// batch allocates and touches only the outputs asked for.
///
/// `into` writes the real outputs given (by slot; `None`, or a shorter list, for the rest) into
/// the caller's memory, `n * size` values each, instead of new buffers: those come back empty.
/// An output written `into` must be wanted.
pub fn run_batch_into<K: Kernel>(
    kernel: &K,
    batch: &[usize],
    inputs: &[Input<'_>],
    wanted: Option<&[bool]>,
    mut into: Vec<Option<&mut [f64]>>,
    keep_going: &mut dyn FnMut() -> bool,
) -> Result<Vec<Buffer>> {
    let n = batch
        .iter()
        .try_fold(1usize, |n, &extent| n.checked_mul(extent))
        .ok_or(Error::OutOfMemory { bytes: usize::MAX })?;
    for input in inputs {
        let strides_fit = input
            .strides
            .as_ref()
            .is_none_or(|strides| strides.len() == batch.len());
        if !strides_fit || input.data.len() < input.rows_needed(batch, n) * input.size {
            return Err(Error::InvalidArgument {
                argument: "batch",
                message: format!(
                    "an input holds {} values, too few for {n} configurations of {}",
                    input.data.len(),
                    input.size
                ),
            });
        }
    }
    let declared = kernel.outputs();
    let keep: Vec<bool> = match wanted {
        Some(flags) if flags.len() == declared.len() => flags.to_vec(),
        Some(_) => {
            return Err(Error::InvalidArgument {
                argument: "outputs",
                message: "one flag per declared output is expected".into(),
            })
        }
        None => vec![true; declared.len()],
    };
    into.resize_with(declared.len(), || None);
    let (mut reals, mut flags): (Vec<Storage<'_>>, Vec<Vec<MaybeUninit<bool>>>) = (
        Vec::with_capacity(declared.len()),
        Vec::with_capacity(declared.len()),
    );
    let mut places = Vec::with_capacity(declared.len());
    for ((output, &kept), destination) in declared.iter().zip(&keep).zip(into) {
        // An output not wanted is written into one row of scratch per chunk instead.
        let rows = if kept { n } else { 0 };
        let len = rows
            .checked_mul(output.size())
            .ok_or(Error::OutOfMemory { bytes: usize::MAX })?;
        match (output.values, destination) {
            (Values::Real, Some(memory)) => {
                if !kept || memory.len() != len {
                    return Err(Error::InvalidArgument {
                        argument: "out",
                        message: format!(
                            "{} holds {} values, expected {len} (and the field asked for)",
                            output.name,
                            memory.len()
                        ),
                    });
                }
                places.push((output.size(), reals.len()));
                reals.push(Storage::Into(memory));
            }
            (Values::Real, None) => {
                places.push((output.size(), reals.len()));
                reals.push(Storage::Owned(try_uninit(len)?));
            }
            (Values::Flag, Some(_)) => {
                return Err(Error::InvalidArgument {
                    argument: "out",
                    message: format!("{} holds flags; only real outputs take out=", output.name),
                })
            }
            (Values::Flag, None) => {
                places.push((output.size(), flags.len()));
                flags.push(try_uninit(len)?);
            }
        }
    }

    // Split every output into per-chunk slices, then regroup them by chunk.
    let n_chunks = n.div_ceil(CHUNK);
    let kinds = |values: Values| {
        declared
            .iter()
            .zip(&keep)
            .filter(move |(o, _)| o.values == values)
            .map(|(o, &kept)| (o.size(), kept))
            .collect::<Vec<_>>()
    };
    let (real_kinds, flag_kinds) = (kinds(Values::Real), kinds(Values::Flag));
    let kept_count = |kinds: &[(usize, bool)]| kinds.iter().filter(|(_, kept)| *kept).count();
    let (kept_reals, kept_flags) = (kept_count(&real_kinds), kept_count(&flag_kinds));
    let mut jobs: Vec<ChunkSlices<'_>> = (0..n_chunks)
        .map(|c| {
            (
                c * CHUNK,
                Vec::with_capacity(kept_reals),
                Vec::with_capacity(kept_flags),
            )
        })
        .collect();
    for (buffer, &(size, kept)) in reals.iter_mut().zip(&real_kinds) {
        if kept {
            let (memory, fresh) = buffer.memory();
            for (job, memory) in jobs.iter_mut().zip(split_chunks(memory, size, n)) {
                job.1.push(Rows { memory, fresh });
            }
        }
    }
    for (buffer, &(size, kept)) in flags.iter_mut().zip(&flag_kinds) {
        if kept {
            for (job, memory) in jobs.iter_mut().zip(split_chunks(buffer, size, n)) {
                job.2.push(Rows {
                    memory,
                    fresh: true,
                });
            }
        }
    }

    let process = |(start, wanted_reals, wanted_flags): ChunkSlices<'_>| -> Result<()> {
        let rows = CHUNK.min(n - start);
        // The outputs not wanted: one row of scratch each, rewritten by every configuration.
        let mut sink_reals: Vec<Vec<f64>> = real_kinds
            .iter()
            .filter(|(_, kept)| !kept)
            .map(|&(size, _)| try_filled(size, 0.0))
            .collect::<Result<_>>()?;
        let mut sink_flags: Vec<Vec<bool>> = flag_kinds
            .iter()
            .filter(|(_, kept)| !kept)
            .map(|&(size, _)| try_filled(size, false))
            .collect::<Result<_>>()?;
        let wanted_reals = wanted_reals.into_iter().map(Rows::initialise).collect();
        let wanted_flags = wanted_flags.into_iter().map(Rows::initialise).collect();
        let mut real_slices = interleave(&real_kinds, wanted_reals, &mut sink_reals);
        let mut flag_slices = interleave(&flag_kinds, wanted_flags, &mut sink_flags);
        let mut chunk = Chunk {
            inputs: ChunkInputs {
                inputs,
                batch,
                start,
                rows,
            },
            reals: &mut real_slices,
            flags: &mut flag_slices,
            places: &places,
            wanted: &keep,
        };
        kernel.run_chunk(&mut kernel.scratch()?, &mut chunk)
    };

    let (threads, pool) = if n_chunks > 1 {
        current_pool()?
    } else {
        (1, None)
    };
    // Groups of chunks, growing while a group takes under 50 ms, so that `keep_going` is asked
    // often enough to answer Ctrl-C quickly and rarely enough to cost nothing.
    let mut group = threads.max(1);
    let mut jobs = jobs.into_iter();
    loop {
        let batch: Vec<ChunkSlices<'_>> = jobs.by_ref().take(group).collect();
        if batch.is_empty() {
            break;
        }
        let started = std::time::Instant::now();
        // Whether `keep_going` already said stop while the workers ran: it is asked once.
        let mut stopped = false;
        let results: Vec<Result<()>> = match &pool {
            // The workers run under the caller's stop flag while the caller, free, asks
            // `keep_going` every 20 ms: a chunk of slow configurations stops mid-way.
            Some(pool) => {
                let token = crate::interrupt::current();
                let caller = std::thread::current();
                std::thread::scope(|scope| {
                    let work = scope.spawn(|| {
                        let _work = crate::interrupt::enter(token.clone());
                        let results: Vec<Result<()>> = pool.install(|| {
                            batch
                                .into_par_iter()
                                .map(|chunk| {
                                    let _work = crate::interrupt::enter(token.clone());
                                    process(chunk)
                                })
                                .collect()
                        });
                        caller.unpark();
                        results
                    });
                    while !work.is_finished() {
                        std::thread::park_timeout(std::time::Duration::from_millis(20));
                        if !stopped && !work.is_finished() && !keep_going() {
                            stopped = true;
                            crate::interrupt::request_stop();
                        }
                    }
                    work.join()
                        .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
                })
            }
            None => batch.into_iter().map(process).collect(),
        };
        results.into_iter().collect::<Result<Vec<()>>>()?;
        if started.elapsed() < std::time::Duration::from_millis(50) {
            group = (group * 2).min(1 << 16);
        }
        if stopped || !keep_going() {
            return Err(Error::Interrupted);
        }
    }
    let (mut reals, mut flags) = (reals.into_iter(), flags.into_iter());
    // Outputs not wanted come back empty.
    Ok(declared
        .iter()
        .filter_map(|output| match output.values {
            Values::Real => reals.next().map(|storage| match storage {
                // Every chunk ran (an error returned above): every row is initialised.
                Storage::Owned(values) => Buffer::Real(assume_initialised(values)),
                // Written into the caller's memory.
                Storage::Into(_) => Buffer::Real(Vec::new()),
            }),
            Values::Flag => flags
                .next()
                .map(|values| Buffer::Flag(assume_initialised(values))),
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::super::kernel::{Output, Row};
    use super::super::pool::{set_threads, threads, MAX_THREADS};
    use super::*;

    /// Doubles its input and adds a second input; fails on negative values.
    struct Affine;
    impl Kernel for Affine {
        type Scratch = ();
        fn scratch(&self) -> Result<()> {
            Ok(())
        }
        fn outputs(&self) -> Vec<Output> {
            vec![Output::real("double", &[2]), Output::real("sum", &[])]
        }
        fn run(&self, _: &mut (), row: &mut Row<'_, '_>) -> Result<()> {
            let x = row.inputs.get(0);
            if x[0] < 0.0 {
                return Err(Error::invalid("x", "", x[0], ">= 0"));
            }
            row.get(0).copy_from_slice(&[2.0 * x[0], 2.0 * x[1]]);
            row.get(1)[0] = x[0] + row.inputs.scalar(1);
            Ok(())
        }
    }

    #[test]
    fn outputs_not_wanted_come_back_empty_and_the_rest_unchanged() {
        let n = 3 * CHUNK + 7;
        let x: Vec<f64> = (0..2 * n).map(|i| i as f64).collect();
        let y: Vec<f64> = (0..n).map(|i| 0.5 * i as f64).collect();
        let inputs = [Input::full(&x, 2), Input::full(&y, 1)];
        let all = run_batch_checked(&Affine, &[n], &inputs, None, &mut || true).unwrap();
        for wanted in [[true, false], [false, true], [false, false]] {
            let some =
                run_batch_checked(&Affine, &[n], &inputs, Some(&wanted), &mut || true).unwrap();
            for (k, keep) in wanted.iter().enumerate() {
                if *keep {
                    assert_eq!(some[k], all[k]);
                } else {
                    assert_eq!(some[k], Buffer::Real(Vec::new()));
                }
            }
        }
        assert!(run_batch_checked(&Affine, &[n], &inputs, Some(&[true]), &mut || true).is_err());
    }

    #[test]
    fn outputs_written_into_the_callers_memory_equal_the_owned_ones() {
        let n = 2 * CHUNK + 5;
        let x: Vec<f64> = (0..2 * n).map(|i| i as f64).collect();
        let y: Vec<f64> = (0..n).map(|i| 0.5 * i as f64).collect();
        let inputs = [Input::full(&x, 2), Input::full(&y, 1)];
        let all = run_batch_checked(&Affine, &[n], &inputs, None, &mut || true).unwrap();
        // Stale values in the memory are overwritten, every one of them.
        let mut memory = vec![f64::NAN; n];
        let out = run_batch_into(
            &Affine,
            &[n],
            &inputs,
            None,
            vec![None, Some(&mut memory)],
            &mut || true,
        )
        .unwrap();
        assert_eq!(out[0], all[0]);
        assert_eq!(out[1], Buffer::Real(Vec::new()));
        assert_eq!(Buffer::Real(memory), all[1]);
        // The wrong size, or memory for an output not wanted, is refused.
        let mut short = vec![0.0; n - 1];
        let refused = run_batch_into(
            &Affine,
            &[n],
            &inputs,
            None,
            vec![None, Some(&mut short)],
            &mut || true,
        );
        assert!(matches!(
            refused,
            Err(Error::InvalidArgument {
                argument: "out",
                ..
            })
        ));
        let mut right = vec![0.0; n];
        let unwanted = run_batch_into(
            &Affine,
            &[n],
            &inputs,
            Some(&[true, false]),
            vec![None, Some(&mut right)],
            &mut || true,
        );
        assert!(unwanted.is_err());
    }

    #[test]
    fn serial_and_parallel_batches_agree() {
        for n in [0, 1, 5, CHUNK, CHUNK + 1, 3 * CHUNK + 7] {
            let x: Vec<f64> = (0..2 * n).map(|i| i as f64).collect();
            let y: Vec<f64> = (0..n).map(|i| 0.5 * i as f64).collect();
            let out = run_batch(&Affine, n, &[Input::full(&x, 2), Input::full(&y, 1)]).unwrap();
            assert_eq!(out[0].len(), 2 * n);
            for j in 0..n {
                assert_eq!(out[0][2 * j], 2.0 * x[2 * j]);
                assert_eq!(out[0][2 * j + 1], 2.0 * x[2 * j + 1]);
                assert_eq!(out[1][j], x[2 * j] + y[j]);
            }
        }
    }

    #[test]
    fn thread_count_does_not_change_results() {
        let n = 5 * CHUNK + 3;
        let x: Vec<f64> = (0..2 * n).map(|i| (i as f64).sin().abs()).collect();
        let y: Vec<f64> = (0..n).map(|i| (i as f64).cos()).collect();
        let inputs = [Input::full(&x, 2), Input::full(&y, 1)];
        set_threads(1).unwrap();
        let serial = run_batch(&Affine, n, &inputs).unwrap();
        set_threads(3).unwrap();
        assert_eq!(threads(), 3);
        let parallel = run_batch(&Affine, n, &inputs).unwrap();
        assert_eq!(serial, parallel);
        assert!(set_threads(0).is_err());
        // Thousands of threads would only take seconds to start and then fail.
        assert!(set_threads(MAX_THREADS + 1).is_err());
    }

    #[test]
    fn lowest_failing_index_is_reported() {
        let n = 4 * CHUNK;
        let mut x = vec![1.0; 2 * n];
        x[2 * (3 * CHUNK + 1)] = -1.0;
        x[2 * (CHUNK + 5)] = -2.0;
        let y = vec![0.0; n];
        let err = run_batch(&Affine, n, &[Input::full(&x, 2), Input::full(&y, 1)]).unwrap_err();
        assert!(matches!(err, Error::AtBatchIndex { index, .. } if index == CHUNK + 5));
    }

    #[test]
    fn a_batch_stops_when_asked() {
        let n = 10 * CHUNK;
        let x = vec![1.0; 2 * n];
        let y = vec![0.0; n];
        let mut asked = 0;
        let inputs = [Input::full(&x, 2), Input::full(&y, 1)];
        let err = run_batch_checked(&Affine, &[n], &inputs, None, &mut || {
            asked += 1;
            false
        })
        .unwrap_err();
        assert_eq!(err, Error::Interrupted);
        assert_eq!(asked, 1);
    }

    #[test]
    fn broadcast_inputs_are_indexed_not_copied() {
        // A (2, 3) batch: x varies along both axes, y is one row for all, z one per column.
        let x: Vec<f64> = (0..12).map(|i| i as f64).collect();
        let y = [100.0];
        let inputs = [
            Input::full(&x, 2),
            Input {
                data: &y,
                size: 1,
                strides: Some(vec![0, 0]),
            },
        ];
        let out = run_batch_checked(&Affine, &[2, 3], &inputs, None, &mut || true).unwrap();
        let Buffer::Real(sums) = &out[1] else {
            panic!("a real output")
        };
        for j in 0..6 {
            assert_eq!(sums[j], x[2 * j] + 100.0);
        }
        let column = [1.0, 2.0, 3.0];
        let per_column = [
            Input::full(&x, 2),
            Input {
                data: &column,
                size: 1,
                strides: Some(vec![0, 1]),
            },
        ];
        let out = run_batch_checked(&Affine, &[2, 3], &per_column, None, &mut || true).unwrap();
        let Buffer::Real(sums) = &out[1] else {
            panic!("a real output")
        };
        for j in 0..6 {
            assert_eq!(sums[j], x[2 * j] + column[j % 3]);
        }
        // Too few rows for the strides: an error, not an out-of-bounds read.
        let short = [
            Input::full(&x, 2),
            Input {
                data: &column[..2],
                size: 1,
                strides: Some(vec![0, 1]),
            },
        ];
        assert!(run_batch_checked(&Affine, &[2, 3], &short, None, &mut || true).is_err());
    }

    #[test]
    fn an_impossible_allocation_is_an_error_not_an_abort() {
        let x = [1.0, 2.0];
        let inputs = [
            Input {
                data: &x,
                size: 2,
                strides: Some(vec![0]),
            },
            Input {
                data: &x[..1],
                size: 1,
                strides: Some(vec![0]),
            },
        ];
        let huge = 1usize << 60;
        assert!(matches!(
            run_batch_checked(&Affine, &[huge], &inputs, None, &mut || true),
            Err(Error::OutOfMemory { .. })
        ));
        assert!(matches!(
            run_batch_checked(&Affine, &[huge, huge], &inputs, None, &mut || true),
            Err(Error::OutOfMemory { .. })
        ));
    }

    #[test]
    fn mismatched_input_length_is_an_error() {
        let err = run_batch(
            &Affine,
            3,
            &[Input::full(&[1.0; 5], 2), Input::full(&[0.0; 3], 1)],
        );
        assert!(err.is_err());
    }
}
