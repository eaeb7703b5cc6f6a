//! What a per-configuration kernel sees: its inputs' rows (broadcast inputs indexed, not
//! copied), its outputs' rows within a chunk (the ones not asked for written into scratch), the
//! named outputs it declares, and the [`Kernel`] trait the batch driver runs.

use crate::error::{Error, Result};

/// The inputs of one configuration (its flat, row-major index `row` in the batch).
pub struct InputRow<'a> {
    inputs: &'a [Input<'a>],
    batch: &'a [usize],
    row: usize,
}

impl<'a> InputRow<'a> {
    /// Input `k`'s values for this configuration.
    #[inline]
    pub fn get(&self, k: usize) -> &'a [f64] {
        let input = &self.inputs[k];
        let start = input.row_of(self.row, self.batch) * input.size;
        &input.data[start..start + input.size]
    }

    /// Input `k` when it has one value per configuration.
    #[inline]
    pub fn scalar(&self, k: usize) -> f64 {
        self.get(k)[0]
    }
}

/// One configuration of a chunk: its inputs, and its outputs within the chunk.
pub struct Row<'a, 'b> {
    /// The configuration's inputs.
    pub inputs: InputRow<'a>,
    /// The real outputs' chunks, in slot order among the real outputs.
    reals: &'a mut [&'b mut [f64]],
    /// The flag outputs' chunks.
    flags: &'a mut [&'b mut [bool]],
    /// Per slot: values per configuration and the position among its kind.
    places: &'a [(usize, usize)],
    /// Per slot: whether the caller asked for it.
    wanted: &'a [bool],
    row: usize,
}

impl Row<'_, '_> {
    /// Whether output `k` was asked for: a kernel may skip computing one that was not (its
    /// slot is then a scratch buffer whose values are dropped).
    #[inline]
    pub fn wants(&self, k: usize) -> bool {
        self.wanted[k]
    }

    /// Where output `k`'s values for this configuration are within its chunk slice: its row,
    /// or the one-row scratch of an output not wanted.
    #[inline]
    fn span(&self, k: usize) -> (usize, std::ops::Range<usize>) {
        let (size, index) = self.places[k];
        let start = if self.wanted[k] { self.row * size } else { 0 };
        (index, start..start + size)
    }

    /// Real output `k` of this configuration (a slot declared `real`).
    #[inline]
    pub fn get(&mut self, k: usize) -> &mut [f64] {
        let (index, span) = self.span(k);
        &mut self.reals[index][span]
    }

    /// Flag output `k` of this configuration (a slot declared `flag`).
    #[inline]
    pub fn flags(&mut self, k: usize) -> &mut [bool] {
        let (index, span) = self.span(k);
        &mut self.flags[index][span]
    }

    /// Several distinct real outputs of this configuration at once (panics on a repeated
    /// slot, which is a programming error of the kernel).
    #[inline]
    pub fn get_disjoint<const N: usize>(&mut self, slots: [usize; N]) -> [&mut [f64]; N] {
        let spans = slots.map(|slot| self.span(slot));
        let chunks = self
            .reals
            .get_disjoint_mut(spans.each_ref().map(|(index, _)| *index))
            .expect("kernel output slots are distinct and in range");
        let mut spans = spans.into_iter();
        chunks.map(|chunk| &mut chunk[spans.next().expect("one span per slot").1])
    }
}

/// Some outputs' rows of a chunk, `None` for those not asked for.
pub type Picked<'s, T, const N: usize> = [Option<&'s mut [T]>; N];

/// The chunks of `slots` among one kind's chunks, `None` for the outputs not wanted.
fn pick<'s, T, const N: usize>(
    chunks: &'s mut [&mut [T]],
    slots: &[usize; N],
    places: &[(usize, usize)],
    wanted: &[bool],
) -> Picked<'s, T, N> {
    debug_assert!(
        slots
            .iter()
            .enumerate()
            .all(|(j, slot)| !slots[..j].contains(slot)),
        "distinct slots"
    );
    let mut picked: Picked<'s, T, N> = std::array::from_fn(|_| None);
    for (index, chunk) in chunks.iter_mut().enumerate() {
        if let Some(j) = slots
            .iter()
            .position(|&slot| wanted[slot] && places[slot].1 == index)
        {
            picked[j] = Some(&mut **chunk);
        }
    }
    picked
}

/// What an output holds: numbers, or flags (0 or 1, handed to Python as `bool`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Values {
    Real,
    Flag,
}

/// The most trailing axes an output has (kept inline: declaring outputs allocates nothing).
const MAX_OUTPUT_AXES: usize = 6;

/// One named output of a kernel and its trailing (per-configuration) shape.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Output {
    pub name: &'static str,
    dims: [usize; MAX_OUTPUT_AXES],
    axes: usize,
    pub values: Values,
}

impl Output {
    fn new(name: &'static str, shape: &[usize], values: Values) -> Self {
        assert!(
            shape.len() <= MAX_OUTPUT_AXES,
            "output {name} declares more than {MAX_OUTPUT_AXES} axes"
        );
        let mut dims = [0; MAX_OUTPUT_AXES];
        dims[..shape.len()].copy_from_slice(shape);
        Output {
            name,
            dims,
            axes: shape.len(),
            values,
        }
    }

    pub fn real(name: &'static str, shape: &[usize]) -> Self {
        Output::new(name, shape, Values::Real)
    }

    pub fn flag(name: &'static str, shape: &[usize]) -> Self {
        Output::new(name, shape, Values::Flag)
    }

    /// The trailing (per-configuration) shape.
    pub fn shape(&self) -> &[usize] {
        &self.dims[..self.axes]
    }

    /// Values per configuration.
    pub fn size(&self) -> usize {
        self.shape().iter().product()
    }
}

/// A per-configuration computation.
pub trait Kernel: Sync {
    /// Working memory reused across the configurations of one chunk.
    type Scratch;
    /// Working memory for one chunk, or [`Error::OutOfMemory`] (never an abort).
    fn scratch(&self) -> Result<Self::Scratch>;
    /// The outputs, in the order of the slots `run` writes; declared once per kernel.
    fn outputs(&self) -> Vec<Output>;
    fn run(&self, scratch: &mut Self::Scratch, row: &mut Row<'_, '_>) -> Result<()>;

    /// The rows of one chunk: one [`Kernel::run`] each, unless the kernel computes several at
    /// once, which it must do bit for bit as `run` would. The error of the lowest failing row
    /// comes back, tagged with its flat batch index.
    fn run_chunk(&self, scratch: &mut Self::Scratch, chunk: &mut Chunk<'_, '_>) -> Result<()> {
        let rows = chunk.inputs.rows;
        run_rows(self, scratch, chunk, 0..rows)
    }
}

/// Rows `rows` of a chunk, one [`Kernel::run`] each, in order; the first error comes back
/// tagged with its flat batch index.
pub fn run_rows<K: Kernel + ?Sized>(
    kernel: &K,
    scratch: &mut K::Scratch,
    chunk: &mut Chunk<'_, '_>,
    rows: std::ops::Range<usize>,
) -> Result<()> {
    let start = chunk.inputs.start;
    for row in rows {
        if crate::interrupt::stop_requested() {
            return Err(Error::Interrupted);
        }
        kernel
            .run(scratch, &mut chunk.row(row))
            .map_err(|e| e.at_batch_index(start + row))?;
    }
    Ok(())
}

/// The inputs of one chunk's rows.
#[derive(Clone, Copy)]
pub struct ChunkInputs<'a> {
    pub(super) inputs: &'a [Input<'a>],
    pub(super) batch: &'a [usize],
    /// The flat batch index of the chunk's first row.
    pub start: usize,
    /// The chunk's rows.
    pub rows: usize,
}

impl<'a> ChunkInputs<'a> {
    /// The inputs of the chunk's row `row`.
    #[inline]
    pub fn row(&self, row: usize) -> InputRow<'a> {
        InputRow {
            inputs: self.inputs,
            batch: self.batch,
            row: self.start + row,
        }
    }
}

/// One chunk of a batch: its rows' inputs, and their outputs.
pub struct Chunk<'a, 'b> {
    /// The rows' inputs.
    pub inputs: ChunkInputs<'a>,
    pub(super) reals: &'a mut [&'b mut [f64]],
    pub(super) flags: &'a mut [&'b mut [bool]],
    pub(super) places: &'a [(usize, usize)],
    pub(super) wanted: &'a [bool],
}

impl<'b> Chunk<'_, 'b> {
    /// The chunk's rows of the real outputs `reals` and the flag outputs `flags` (each slot
    /// distinct, of its kind), `None` for those not asked for.
    pub fn wanted<const R: usize, const F: usize>(
        &mut self,
        reals: [usize; R],
        flags: [usize; F],
    ) -> (Picked<'_, f64, R>, Picked<'_, bool, F>) {
        (
            pick(self.reals, &reals, self.places, self.wanted),
            pick(self.flags, &flags, self.places, self.wanted),
        )
    }

    /// The chunk's row `row`: its inputs and outputs.
    #[inline]
    pub fn row(&mut self, row: usize) -> Row<'_, 'b> {
        Row {
            inputs: self.inputs.row(row),
            reals: self.reals,
            flags: self.flags,
            places: self.places,
            wanted: self.wanted,
            row,
        }
    }
}

/// An input array of `size` values per configuration, row-major. `strides`: its row stride
/// along each axis of the batch (0 where it broadcasts), so a broadcast input is indexed, not
/// copied once per configuration; `None` when it holds one row per configuration in order.
#[derive(Clone, Debug)]
pub struct Input<'a> {
    /// The values.
    pub data: &'a [f64],
    /// Values per configuration.
    pub size: usize,
    /// Row strides along the batch axes, or `None` for one row per configuration.
    pub strides: Option<Vec<usize>>,
}

impl<'a> Input<'a> {
    /// An input with one row of `size` values per configuration, in order.
    #[cfg(test)]
    pub fn full(data: &'a [f64], size: usize) -> Self {
        Input {
            data,
            size,
            strides: None,
        }
    }

    /// The row that configuration `row` (flat, row-major in `batch`) reads.
    #[inline]
    fn row_of(&self, row: usize, batch: &[usize]) -> usize {
        match &self.strides {
            None => row,
            Some(strides) => {
                let (mut rest, mut offset) = (row, 0);
                for (&extent, &stride) in batch.iter().zip(strides).rev() {
                    offset += (rest % extent) * stride;
                    rest /= extent;
                }
                offset
            }
        }
    }

    /// The rows this input must hold for a batch of shape `batch`.
    pub(super) fn rows_needed(&self, batch: &[usize], n: usize) -> usize {
        match &self.strides {
            None => n,
            Some(strides) if n > 0 => {
                1 + batch
                    .iter()
                    .zip(strides)
                    .map(|(&extent, &stride)| (extent - 1) * stride)
                    .sum::<usize>()
            }
            Some(_) => 0,
        }
    }
}
