//! Running a fused op's independent per-band work: one rayon task a band when the pool has more than one
//! thread, else in order on the calling thread. (At one thread, handing the bands to rayon's worker made
//! STORN's step 29% slower: the buffers it allocated were then freed on another thread.)

use rayon::prelude::*;

/// `f(0), ..., f(k - 1)`, in parallel when rayon's pool has more than one thread.
pub fn per_band<R: Send>(k: usize, f: impl Fn(usize) -> R + Sync + Send) -> Vec<R> {
    if rayon::current_num_threads() > 1 {
        (0..k).into_par_iter().map(f).collect()
    } else {
        (0..k).map(f).collect()
    }
}
