//! Output formats of a completed table: the paper's adapted Radiant BSDF file, the Zemax /
//! Radiant BSDF in its own specular-centred coordinates, a flat TSV, DIALux's r-table, and
//! Radiance's XML BSDF (an isotropic tensor tree).

pub mod bsdf;
pub mod radiance;
pub mod rtb;
pub mod tsv;
pub mod zemax;

use std::fmt;
use std::path::{Path, PathBuf};

/// A table file that could not be read back.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub struct FormatError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line, when the problem is on a line.
    pub line: Option<usize>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for FormatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{}: {}", self.path.display(), l, self.message),
            None => write!(f, "{}: {}", self.path.display(), self.message),
        }
    }
}

/// Reads a completed table, BSDF if the file name ends in `.bsdf`, else TSV.
pub fn read_table(path: &Path) -> Result<crate::table::BrdfTable, FormatError> {
    read_table_with_u(path).map(|(t, _)| t)
}

/// [`read_table`], with the TSV's uncertainty column `u` when it has one (a BSDF file holds
/// none).
pub fn read_table_with_u(
    path: &Path,
) -> Result<(crate::table::BrdfTable, Option<crate::table::BrdfTable>), FormatError> {
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("bsdf"))
    {
        let f = bsdf::read(path)?;
        if let Some(((i, j, k), &q)) = f
            .table
            .q
            .indexed_iter()
            .find(|(_, &q)| check_value(path, None, q).is_err())
        {
            let t = &f.table;
            return Err(format_err(
                path,
                None,
                format!(
                    "at (θi, φr, θr) = ({}, {}, {}): {}",
                    t.ti[i],
                    t.phr[j],
                    t.tr[k],
                    check_value(path, None, q).unwrap_err().message
                ),
            ));
        }
        Ok((f.table, None))
    } else {
        tsv::read_with_u(path)
    }
}

/// A table value as the raw reader would take it: 0 or of magnitude
/// [`crate::raw::Q_SMALLEST`] … [`crate::raw::Q_LARGEST`] (sr⁻¹). Negative values pass: the
/// paper's method writes them in the grazing corner, and `gonio rtable` refuses them where it
/// reads. 5e-324 everywhere read as a class R1 surface, one cell at 1e308 as Qd = inf.
pub(crate) fn check_value(path: &Path, line: Option<usize>, q: f64) -> Result<(), FormatError> {
    use crate::raw::{Q_LARGEST, Q_SMALLEST};
    if q == 0.0 || (Q_SMALLEST..=Q_LARGEST).contains(&q.abs()) {
        return Ok(());
    }
    Err(format_err(
        path,
        line,
        format!(
            "q = {q:e} is no luminance coefficient (0, or {Q_SMALLEST:e} to {Q_LARGEST:e} sr⁻¹)"
        ),
    ))
}

/// Largest uncertainty of ln q a table may state (k = 1): e^50 is far past any meaning.
pub const U_LARGEST: f64 = 50.0;

/// An uncertainty `u` of ln q: finite, 0 … [`U_LARGEST`].
pub(crate) fn check_u(path: &Path, line: Option<usize>, u: f64) -> Result<(), FormatError> {
    if (0.0..=U_LARGEST).contains(&u) {
        return Ok(());
    }
    Err(format_err(
        path,
        line,
        format!("u = {u} is no standard uncertainty of ln q (0 to {U_LARGEST})"),
    ))
}

/// Significant digits of the q and TIS values written to the table files. Eight digits hold
/// every value to a relative 5·10⁻⁸ (half a unit in the 8th digit), far below the
/// instrument's ~2 % noise and the completion's own error, and halve the files against the 17
/// digits of a full round trip. Angles are written in full (they must find their grid node).
pub const DIGITS: u32 = 8;

/// Exact powers of ten representable in f64.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// `a · 10^p`, one rounding when |p| ≤ 22 (every q value of a table).
fn scale(a: f64, p: i32) -> f64 {
    match p.unsigned_abs() as usize {
        k if k < POW10.len() && p >= 0 => a * POW10[k],
        k if k < POW10.len() => a / POW10[k],
        _ => a * 10f64.powi(p),
    }
}

/// The text of `v` rounded to [`DIGITS`] significant digits, in the shortest decimal that
/// reads back as that rounded value: trailing zeros dropped, plain notation from 1e-5 to
/// 1e9, scientific (`1.2345e-7`) outside. A value that already has at most 8 significant
/// digits (`0.05`) reads back bit for bit. Written into `buf`; returns the length (the bytes
/// of `buf` after it are scratch).
///
/// Hand-written rather than taken from a shortest-float crate: those (ryu, zmij) give the
/// shortest string that round-trips the full double, i.e. up to 17 digits; what the files
/// need is the shortest string at 8 digits, which is one scaled rounding to an integer
/// mantissa and its digits — no parsing, no allocation, no `fmt` machinery. Every piece is
/// placed with a fixed 8-byte copy and the length then advanced by what counts: a copy of a
/// variable length is a call to `memcpy`, and those calls took as long as the rest of the
/// formatting (profile of `gonio complete --grid 1`). A core formats a million cells in
/// about 10 ms.
#[inline(always)]
pub fn value_text(v: f64, buf: &mut [u8; 32]) -> usize {
    /// Stores the 8 bytes of `word` (little-endian: its low byte first) at `buf[at..]`,
    /// returns `at + len`: the caller keeps the first `len` of them.
    #[inline(always)]
    fn put8(buf: &mut [u8; 32], at: usize, word: u64, len: usize) -> usize {
        buf[at..at + 8].copy_from_slice(&word.to_le_bytes());
        at + len
    }
    let a = v.abs();
    // 0, NaN, ±∞ and magnitudes far outside any q go the slow way, out of line, so that the
    // common path is small enough to inline into the loops that write a table.
    if !(1e-280..=1e280).contains(&a) {
        return value_text_rare(v, buf);
    }
    // The sign, kept only for a negative value (the next store overwrites it otherwise).
    buf[0] = b'-';
    let mut len = usize::from(v < 0.0);
    /// 10^DIGITS.
    const TOP: u64 = 100_000_000;
    // floor(log10 a) is floor(e2·log10 2) or one more, e2 the binary exponent.
    let e2 = ((a.to_bits() >> 52) as i32) - 1023;
    let mut e = (e2 * 78_913) >> 18;
    // Rounded to the nearest integer, ties up (x ≥ 10^6 here, so adding ½ is exact enough;
    // `f64::round` is a library call on the baseline x86-64 target). Below 2^63, so the
    // conversion through i64 is exact (and cheaper than to u64).
    let mantissa = |e: i32| (scale(a, DIGITS as i32 - 1 - e) + 0.5) as i64 as u64;
    let mut m = mantissa(e);
    // One decade up when the estimate was low or rounding carried to 10^DIGITS.
    if m >= TOP {
        e += 1;
        m = mantissa(e).min(TOP - 1);
    }
    // The eight digits, one per byte of a word, the first in the low byte; trailing zeros
    // (zero high bytes) not counted.
    let d = digit_bytes(m);
    let n = (8 - (d.leading_zeros() / 8) as usize).max(1);
    let ascii = d + 0x3030_3030_3030_3030;
    // The digits from the k-th on (k < 8), in the low bytes.
    let from = |k: usize| ascii >> (8 * k);
    if (-5..0).contains(&e) {
        len = put8(buf, len, u64::from_le_bytes(*b"0.000000"), (1 - e) as usize);
        len = put8(buf, len, ascii, n);
    } else if (0..9).contains(&e) {
        if n as i32 <= e + 1 {
            len = put8(buf, len, ascii, n);
            len = put8(buf, len, 0x3030_3030_3030_3030, (e + 1 - n as i32) as usize);
        } else {
            let int = e as usize + 1;
            len = put8(buf, len, ascii, int);
            buf[len] = b'.';
            len = put8(buf, len + 1, from(int), n - int);
        }
    } else {
        buf[len] = ascii as u8;
        len += 1;
        if n > 1 {
            buf[len] = b'.';
            len = put8(buf, len + 1, from(1), n - 1);
        }
        buf[len] = b'e';
        len = put_exponent(buf, len + 1, e);
    }
    len
}

/// [`value_text`] of 0, NaN, ±∞ and magnitudes outside 1e-280…1e280: Rust's own exact
/// formatting, rounded to [`DIGITS`] digits.
#[cold]
#[inline(never)]
fn value_text_rare(v: f64, buf: &mut [u8; 32]) -> usize {
    if v == 0.0 {
        buf[0] = b'0';
        return 1;
    }
    if !v.is_finite() {
        return put_slow(buf, 0, v.to_string().as_bytes());
    }
    let len = usize::from(v < 0.0);
    buf[0] = b'-';
    // No power-of-ten table reaches there: format, parse back, write the shortest.
    let r: f64 = format!("{:.7e}", v.abs()).parse().unwrap_or(v.abs());
    put_slow(buf, len, format!("{r:e}").as_bytes())
}

/// Writes the decimal exponent `e` (|e| < 1000) at `buf[at..]` as `e.to_string()` would,
/// returns the new length.
fn put_exponent(buf: &mut [u8; 32], mut at: usize, e: i32) -> usize {
    if e < 0 {
        buf[at] = b'-';
        at += 1;
    }
    let u = e.unsigned_abs();
    if u >= 100 {
        buf[at] = b'0' + (u / 100 % 10) as u8;
        at += 1;
    }
    if u >= 10 {
        buf[at] = b'0' + (u / 10 % 10) as u8;
        at += 1;
    }
    buf[at] = b'0' + (u % 10) as u8;
    at + 1
}

/// The eight decimal digits of `m` < 10⁸ as the bytes of a word (values 0–9, the first
/// digit in the low byte), computed in the word's lanes at once ("SWAR"): 4-digit halves in
/// two 32-bit lanes, split into 2-digit quarters in 16-bit lanes, then into digits in bytes.
/// Each split is a multiply-shift division exact over its lane's range (x/100 = x·10486 ≫ 20
/// for x < 10⁴, x/10 = x·103 ≫ 10 for x < 100), and the digits come out in one register:
/// written byte by byte and read back as a word, they stalled the store (profile).
fn digit_bytes(m: u64) -> u64 {
    debug_assert!(m < 100_000_000);
    let x = (m / 10_000) | ((m % 10_000) << 32);
    let hundreds = ((x * 10_486) >> 20) & 0x0000_007f_0000_007f;
    let x = hundreds | ((x - hundreds * 100) << 16);
    let tens = ((x * 103) >> 10) & 0x000f_000f_000f_000f;
    tens | ((x - tens * 10) << 8)
}

/// Copies `bytes` to `buf[at..]` (the rare paths), returns the new length.
fn put_slow(buf: &mut [u8; 32], at: usize, bytes: &[u8]) -> usize {
    buf[at..at + bytes.len()].copy_from_slice(bytes);
    at + bytes.len()
}

/// Appends `v` as [`value_text`] writes it.
#[inline]
pub fn push_value(out: &mut Vec<u8>, v: f64) {
    // Written in place, in 32 zeroed bytes then cut back to the text's length: through a
    // buffer on the stack, the copy into `out` (a variable-length `memcpy`, or a fixed
    // 32-byte load of bytes just stored in pieces) cost as much as the formatting.
    let len = out.len();
    out.resize(len + 32, 0);
    let buf: &mut [u8; 32] = (&mut out[len..])
        .try_into()
        .expect("32 bytes were just added");
    let n = value_text(v, buf);
    out.truncate(len + n);
}

/// Appends `values` as [`value_text`] writes them, each followed by `sep` but the last
/// followed by `end`: a line of a table. Written in place like [`push_value`], with one
/// resize for the whole line rather than a capacity check per value.
pub fn push_line(out: &mut Vec<u8>, values: &[f64], sep: u8, end: u8) {
    let start = out.len();
    out.resize(start + values.len() * 33 + 1, 0);
    let mut at = start;
    for &v in values {
        let buf: &mut [u8; 32] = (&mut out[at..at + 32])
            .try_into()
            .expect("33 bytes per value were added");
        at += value_text(v, buf);
        out[at] = sep;
        at += 1;
    }
    if values.is_empty() {
        at += 1;
    }
    out[at - 1] = end;
    out.truncate(at);
}

/// `v` as [`value_text`] writes it.
pub fn format_value(v: f64) -> String {
    let mut buf = [0u8; 32];
    let n = value_text(v, &mut buf);
    String::from_utf8_lossy(&buf[..n]).into_owned()
}

/// Blocks formatted ahead of the one being written, per formatting thread, at most.
const WINDOW: usize = 4;

/// Writes `head`, then blocks `0..n`, then `tail` to `out`, in that order. Block `i` is what
/// `block(i, buf)` appends to an empty `buf`.
///
/// The blocks are formatted on [`rayon::current_num_threads`] threads, each taking the next
/// block nobody has taken yet, while the calling thread writes the finished ones in order as
/// they come. So writing (for a file, the kernel's copy into the page cache: 10–16 ms for
/// the 18 MB of a 1° BSDF file, and the disk's own writing, which
/// [`crate::atomic::AtomicFile`] starts as the file grows) runs alongside the formatting
/// instead of after it, no whole-file buffer is built and copied, and at most [`WINDOW`]
/// blocks per thread are held at a time, in buffers that are reused (their pages are faulted
/// in once, not per block).
///
/// Written here over `std::thread::scope` rather than with rayon: its ordered
/// `par_iter().collect()` hands back nothing before the last block is done, and its
/// streaming `par_bridge` gives up the order; the rest is an index counter, a channel and a
/// free list.
///
/// # Panics
/// If `block` panics (the panic is passed on once the other threads are done).
pub(crate) fn stream_blocks<W, F>(
    out: &mut W,
    head: &[u8],
    n: usize,
    block: F,
    tail: &[u8],
) -> std::io::Result<()>
where
    W: std::io::Write + ?Sized,
    F: Fn(usize, &mut Vec<u8>) + Sync,
{
    use std::sync::{mpsc, Condvar, Mutex};

    /// What the formatting threads share with the writer.
    struct Queue {
        /// The next block nobody has taken.
        next: usize,
        /// Blocks written so far.
        written: usize,
        /// The writer failed: take no more blocks.
        stop: bool,
        /// Buffers of written blocks, to reuse.
        free: Vec<Vec<u8>>,
    }

    /// Stops every thread when a formatting thread panics, so that none waits for a block
    /// that will never come.
    struct StopOnPanic<'a>(&'a Mutex<Queue>, &'a Condvar);
    impl Drop for StopOnPanic<'_> {
        fn drop(&mut self) {
            if std::thread::panicking() {
                self.0.lock().unwrap_or_else(|e| e.into_inner()).stop = true;
                self.1.notify_all();
            }
        }
    }

    out.write_all(head)?;
    let threads = rayon::current_num_threads().clamp(1, n.max(1));
    let window = WINDOW * threads;
    let queue = Mutex::new(Queue {
        next: 0,
        written: 0,
        stop: false,
        free: Vec::new(),
    });
    let room = Condvar::new();
    let lock = || queue.lock().unwrap_or_else(|e| e.into_inner());
    let result = std::thread::scope(|scope| {
        let (done, finished) = mpsc::channel::<(usize, Vec<u8>)>();
        for _ in 0..threads {
            let done = done.clone();
            let (block, room, lock, queue) = (&block, &room, &lock, &queue);
            scope.spawn(move || {
                let _stop = StopOnPanic(queue, room);
                loop {
                    let (i, mut buf) = {
                        let mut q = lock();
                        while !q.stop && q.next < n && q.next >= q.written + window {
                            q = room.wait(q).unwrap_or_else(|e| e.into_inner());
                        }
                        if q.stop || q.next >= n {
                            return;
                        }
                        q.next += 1;
                        (q.next - 1, q.free.pop().unwrap_or_default())
                    };
                    buf.clear();
                    block(i, &mut buf);
                    if done.send((i, buf)).is_err() {
                        return;
                    }
                }
            });
        }
        drop(done);
        // Finished blocks that arrived before their turn, by index.
        let mut pending: Vec<Option<Vec<u8>>> = (0..n).map(|_| None).collect();
        let mut next = 0;
        let mut written = Ok(());
        while next < n {
            // Every sender gone before the last block: a formatting thread panicked, and
            // the scope passes the panic on.
            let Ok((i, buf)) = finished.recv() else { break };
            pending[i] = Some(buf);
            while let Some(buf) = pending.get_mut(next).and_then(Option::take) {
                written = out.write_all(&buf);
                next += 1;
                let mut q = lock();
                q.written = next;
                q.stop = written.is_err();
                q.free.push(buf);
                room.notify_all();
                if written.is_err() {
                    break;
                }
            }
            if written.is_err() {
                break;
            }
        }
        written
    });
    result?;
    out.write_all(tail)
}

/// The bytes [`stream_blocks`] writes, in memory; `size` is the expected length (a capacity
/// hint).
pub(crate) fn blocks_to_bytes<F>(
    head: &[u8],
    n: usize,
    block: F,
    tail: &[u8],
    size: usize,
) -> Vec<u8>
where
    F: Fn(usize, &mut Vec<u8>) + Sync,
{
    let mut out = Vec::with_capacity(size);
    stream_blocks(&mut out, head, n, block, tail).expect("writing to memory does not fail");
    out
}

/// Writes what [`stream_blocks`] writes to `path` atomically and durably
/// ([`crate::atomic::AtomicFile`]): the temporary file is fsynced, renamed and its directory
/// fsynced once the last block is written.
pub(crate) fn write_blocks<F>(
    path: &Path,
    head: &[u8],
    n: usize,
    block: F,
    tail: &[u8],
) -> std::io::Result<()>
where
    F: Fn(usize, &mut Vec<u8>) + Sync,
{
    let mut f = crate::atomic::AtomicFile::create(path)?;
    stream_blocks(&mut f, head, n, block, tail)?;
    f.commit()
}

pub(crate) fn format_err(
    path: &Path,
    line: Option<usize>,
    message: impl Into<String>,
) -> FormatError {
    FormatError {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

/// A table's text, without a leading byte order mark.
pub(crate) fn read_text(path: &Path) -> Result<String, FormatError> {
    std::fs::read_to_string(path)
        .map(|t| crate::raw::strip_bom(&t).to_string())
        .map_err(|e| format_err(path, None, format!("cannot read: {e}")))
}

pub(crate) fn parse_f64(path: &Path, line: usize, s: &str) -> Result<f64, FormatError> {
    s.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| format_err(path, Some(line), format!("'{s}' is not a finite number")))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Block `i` of the order tests: its index, then a length and cost that vary.
    fn numbered(i: usize, b: &mut Vec<u8>) {
        let len = (i * 7919) % 5000;
        b.extend_from_slice(format!("<{i}>").as_bytes());
        b.extend((0..len).map(|k| b'a' + ((i + k) % 26) as u8));
        if i.is_multiple_of(3) {
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
    }

    #[test]
    fn streamed_blocks_come_in_order() {
        for threads in [1, 2, 3, 8] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            for n in [0, 1, 2, 5, 33, 200] {
                let mut want = b"head\n".to_vec();
                (0..n).for_each(|i| numbered(i, &mut want));
                want.extend_from_slice(b"tail\n");
                let got = pool.install(|| blocks_to_bytes(b"head\n", n, numbered, b"tail\n", 0));
                assert!(got == want, "{threads} threads, {n} blocks");
                let d = tempfile::tempdir().unwrap();
                let p = d.path().join("blocks.txt");
                pool.install(|| write_blocks(&p, b"head\n", n, numbered, b"tail\n"))
                    .unwrap();
                assert!(
                    std::fs::read(&p).unwrap() == want,
                    "{threads} threads, {n} blocks"
                );
            }
        }
    }

    /// A sink that fails once it has taken `left` bytes.
    struct Failing {
        left: usize,
    }

    impl std::io::Write for Failing {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if buf.len() > self.left {
                return Err(std::io::Error::other("disk full"));
            }
            self.left -= buf.len();
            Ok(buf.len())
        }

        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// A failed write stops the formatting threads and is returned; a panicking block is
    /// passed on. Neither leaves a thread waiting.
    #[test]
    fn a_failed_write_or_a_panic_ends_the_stream() {
        let mut sink = Failing { left: 20_000 };
        let e = stream_blocks(&mut sink, b"head", 1000, numbered, b"tail").unwrap_err();
        assert_eq!(e.to_string(), "disk full");
        let panicked = std::panic::catch_unwind(|| {
            blocks_to_bytes(
                b"",
                1000,
                |i, b| {
                    assert!(i != 17, "block 17 fails");
                    numbered(i, b)
                },
                b"",
                0,
            )
        });
        assert!(panicked.is_err());
    }

    /// What each writer streams to its file is, byte for byte, the in-memory text.
    #[test]
    fn streamed_files_equal_the_in_memory_bytes() {
        let ti = vec![0.0, 7.5, 30.0, 60.0, 89.0];
        let phr: Vec<f64> = (0..=12).map(|j| j as f64 * 15.0).collect();
        let tr: Vec<f64> = (0..=17).map(|k| k as f64 * 5.0).collect();
        let mut t = crate::table::BrdfTable::zeros(ti, phr, tr);
        let mut u = t.clone();
        for ((i, j, k), v) in t.q.indexed_iter_mut() {
            *v = 0.02
                + ((i * 31 + j * 7 + k) as f64).sin().abs() / 3.0 * 10f64.powi(k as i32 % 9 - 4);
        }
        u.q.iter_mut()
            .enumerate()
            .for_each(|(n, v)| *v = 0.01 + n as f64 * 1e-5);
        let d = tempfile::tempdir().unwrap();
        let file = |name: &str| d.path().join(name);
        let rho = t.rho_all();
        bsdf::write(&file("a.bsdf"), &t, "Measured").unwrap();
        bsdf::write_with_tis(&file("b.bsdf"), &t, "Measured", &rho).unwrap();
        let want = bsdf::to_string(&t, "Measured");
        assert!(std::fs::read(file("a.bsdf")).unwrap() == want.as_bytes());
        assert!(std::fs::read(file("b.bsdf")).unwrap() == want.as_bytes());
        assert!(bsdf::to_bytes_with_tis(&t, "Measured", &rho) == want.as_bytes());
        tsv::write(&file("a.tsv"), &t).unwrap();
        tsv::write_with(&file("u.tsv"), &t, Some(&u)).unwrap();
        assert!(std::fs::read(file("a.tsv")).unwrap() == tsv::to_bytes(&t));
        assert!(std::fs::read(file("u.tsv")).unwrap() == tsv::to_bytes_with(&t, Some(&u)));
        zemax::write(&file("z.bsdf"), &t, "Measured").unwrap();
        zemax::write_with_tis(&file("y.bsdf"), &t, "Measured", &rho).unwrap();
        let want = zemax::to_string(&t, "Measured");
        assert!(std::fs::read(file("z.bsdf")).unwrap() == want.as_bytes());
        assert!(std::fs::read(file("y.bsdf")).unwrap() == want.as_bytes());
        // Nothing left behind but the outputs.
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 6);
    }

    /// The value rounded to 8 significant digits the slow, obvious way: Rust's own exact
    /// formatting in scientific notation, parsed back.
    fn reference(v: f64) -> f64 {
        format!("{v:.7e}").parse().unwrap()
    }

    #[test]
    fn values_read_back_at_eight_significant_digits() {
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        for i in 0..200_000 {
            // xorshift: values over 30 decades, both signs.
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let mant = 1.0 + (x >> 11) as f64 / (1u64 << 53) as f64 * 9.0;
            let v = mant * 10f64.powi((i % 31) - 20) * if i % 5 == 0 { -1.0 } else { 1.0 };
            let s = format_value(v);
            let back: f64 = s.parse().unwrap();
            let rel = ((back - v) / v).abs();
            assert!(rel <= 5.000001e-8, "{v:e} → {s}: {rel:e}");
            // Correctly rounded but for exact ties, which the scaling may break either way.
            let r = reference(v);
            assert!(
                back == r || ((back - r) / r).abs() < 1.1e-7,
                "{v:e} → {s} vs {r:e}"
            );
            // Shortest: no trailing zero in a fraction, at most 8 digits.
            let mantissa = s.split('e').next().unwrap();
            assert!(!(mantissa.contains('.') && mantissa.ends_with('0')), "{s}");
            let digits = mantissa
                .trim_start_matches(['-', '0', '.'])
                .replace('.', "");
            assert!(digits.trim_end_matches('0').len() <= 8, "{s}");
            // Formatting what was read back gives the same text.
            assert_eq!(format_value(back), s);
        }
    }

    #[test]
    fn a_line_is_its_values_joined() {
        let values = [
            0.05,
            -1.5e-7,
            123456789.0,
            0.0,
            2.5e9,
            f64::NAN,
            0.012345678,
            7.0,
        ];
        for n in 0..=values.len() {
            let mut want = b"x".to_vec();
            for (k, &v) in values[..n].iter().enumerate() {
                if k > 0 {
                    want.push(b' ');
                }
                push_value(&mut want, v);
            }
            want.push(b'\n');
            let mut got = b"x".to_vec();
            push_line(&mut got, &values[..n], b' ', b'\n');
            assert_eq!(
                String::from_utf8(got).unwrap(),
                String::from_utf8(want).unwrap()
            );
        }
    }

    #[test]
    fn digit_bytes_are_the_decimal_digits() {
        for m in (0..100_000_000u64)
            .step_by(9_973)
            .chain([99_999_999, 10_000_000, 1])
        {
            let want: Vec<u8> = format!("{m:08}").bytes().map(|b| b - b'0').collect();
            assert_eq!(digit_bytes(m).to_le_bytes().to_vec(), want, "{m}");
        }
    }

    #[test]
    fn short_values_are_exact_and_plain() {
        for (v, want) in [
            (0.05, "0.05"),
            (0.0, "0"),
            (1.0, "1"),
            (120.0, "120"),
            (0.30000000000000004, "0.3"),
            (0.123456789, "0.12345679"),
            (99999999.7, "100000000"),
            (2.5e9, "2.5e9"),
            (1.5e-7, "1.5e-7"),
            (-0.0125, "-0.0125"),
            (0.00001, "0.00001"),
            (123456789.0, "123456790"),
            (-0.0, "0"),
            (1.5e-100, "1.5e-100"),
            (1e100, "1e100"),
            (-1.23456789e-10, "-1.2345679e-10"),
            (1e-300, "1e-300"),
            (-2.5e300, "-2.5e300"),
            (f64::NAN, "NaN"),
            (f64::NEG_INFINITY, "-inf"),
        ] {
            let s = format_value(v);
            assert_eq!(s, want, "{v}");
        }
        for v in [0.05, 0.1234, 3.75e-3, 42.0] {
            assert_eq!(format_value(v).parse::<f64>().unwrap(), v);
        }
    }
}
