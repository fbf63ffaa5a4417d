//! [`ArrayPool`]: the numpy result arrays of `step`, recycled between calls.

use numpy::{Element, IxDyn, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// Result arrays handed out and recycled once nobody else holds them.
///
/// Allocating a numpy array costs more than a CartPole step. An array whose
/// only reference is this pool's (refcount 1: the caller dropped it and no
/// view of it exists) can be refilled and returned again; every array a
/// caller still holds is left untouched, so no two live results ever share
/// memory.
pub(crate) struct ArrayPool<T> {
    arrays: Vec<Py<PyArrayDyn<T>>>,
    next: usize,
}

/// How many arrays a pool keeps: an RL loop holds one or two results while
/// stepping; more live ones get fresh arrays.
const POOL_SIZE: usize = 4;

impl<T: Element + Copy> ArrayPool<T> {
    pub(crate) fn new() -> Self {
        Self {
            arrays: Vec::with_capacity(POOL_SIZE),
            next: 0,
        }
    }

    /// An array of `shape` holding `data` (row-major), recycled if possible.
    pub(crate) fn emit<'py>(&mut self, py: Python<'py>, shape: &[usize], data: &[T]) -> Bound<'py, PyArrayDyn<T>> {
        let arr = self.acquire(py, shape);
        // SAFETY: `acquire` returns an array nobody else references.
        if let Ok(dst) = unsafe { arr.as_slice_mut() } {
            dst.copy_from_slice(data);
        }
        arr
    }

    /// An array of `shape` that nobody else references, recycled if
    /// possible, for the caller to fill completely before handing it out.
    pub(crate) fn acquire<'py>(&mut self, py: Python<'py>, shape: &[usize]) -> Bound<'py, PyArrayDyn<T>> {
        let type_num = T::get_dtype(py).num();
        let mut k = 0;
        while k < self.arrays.len() {
            let i = (self.next + k) % self.arrays.len();
            match check_reusable(self.arrays[i].bind(py), shape, type_num) {
                Reuse::Yes => {
                    self.next = (i + 1) % self.arrays.len();
                    return self.arrays[i].bind(py).clone();
                }
                Reuse::Busy => k += 1,
                Reuse::Evict => {
                    // Changed in place or weakly referenced: let it go, so it
                    // is freed as soon as the caller's last reference is.
                    self.arrays.swap_remove(i);
                }
            }
        }
        let fresh = PyArrayDyn::<T>::zeros(py, IxDyn(shape), false);
        if self.arrays.len() < POOL_SIZE {
            self.arrays.push(fresh.clone().unbind());
        } else {
            self.arrays[self.next] = fresh.clone().unbind();
            self.next = (self.next + 1) % POOL_SIZE;
        }
        fresh
    }
}

/// Whether a pooled array can be refilled: only the pool references it, no
/// weak reference exists, and it is still the contiguous, writeable array of
/// this shape and dtype it was created as (a caller may have reshaped it or
/// changed its dtype in place).
fn check_reusable<T>(arr: &Bound<'_, PyArrayDyn<T>>, shape: &[usize], type_num: std::os::raw::c_int) -> Reuse {
    // SAFETY: reading the header fields of a live numpy array.
    unsafe {
        let f = &(*arr.as_array_ptr()).fields;
        let dims_ok = f.nd as usize == shape.len()
            && shape
                .iter()
                .enumerate()
                .all(|(i, &d)| *f.dimensions.add(i) == d as numpy::npyffi::npy_intp);
        let intact = dims_ok
            && (*f.descr).fields.type_num == type_num
            && f.flags & numpy::npyffi::NPY_ARRAY_WRITEABLE != 0
            && f.flags & numpy::npyffi::NPY_ARRAY_C_CONTIGUOUS != 0
            && f.flags & numpy::npyffi::NPY_ARRAY_OWNDATA != 0
            && f.weakreflist.is_null();
        if !intact {
            Reuse::Evict
        } else if pyo3::ffi::Py_REFCNT(arr.as_ptr()) == 1 {
            Reuse::Yes
        } else {
            Reuse::Busy
        }
    }
}

enum Reuse {
    Yes,
    Busy,
    Evict,
}
