//! Numbers read in place from a library file mapped read-only into memory
//! (reference §5.3): a large safetensors file is not copied, so a library of
//! 10^6 states is ready as soon as its numbers are checked, and its resident
//! memory is the page cache the file occupies anyway, shared with every other
//! reader of the file.
//!
//! A mapped file must not change while it is served: replace it by writing a
//! new file and renaming it over the old one (as `fechner build` and the
//! safetensors libraries do), never by rewriting it in place.

use std::fmt;
use std::marker::PhantomData;
use std::path::Path;
use std::sync::Arc;

/// A whole file, mapped read-only.
pub(super) struct MappedFile(filebuffer::FileBuffer);

impl MappedFile {
    /// Maps the file at `path`.
    pub(super) fn open(path: &Path) -> std::io::Result<Arc<MappedFile>> {
        filebuffer::FileBuffer::open(path).map(|f| Arc::new(MappedFile(f)))
    }

    /// The file's bytes.
    pub(super) fn bytes(&self) -> &[u8] {
        &self.0
    }

    /// Asks the kernel to read `len` bytes from `begin` ahead of their use
    /// (a file not yet in the page cache is then read in large pieces).
    pub(super) fn read_ahead(&self, begin: usize, len: usize) {
        if begin
            .checked_add(len)
            .is_some_and(|end| end <= self.0.len())
            && len > 0
        {
            self.0.prefetch(begin, len);
        }
    }
}

/// Numbers of type `T` at a byte range of a mapped file: their bytes are
/// aligned for `T`, a whole number of `T`, and little-endian (checked when
/// made).
pub struct Mapped<T> {
    file: Arc<MappedFile>,
    begin: usize,
    end: usize,
    of: PhantomData<T>,
}

impl<T: bytemuck::Pod> Mapped<T> {
    /// The numbers at bytes `begin..end` of `file`, if that range is in the
    /// file and its bytes can be read in place as `T` on this machine.
    pub(super) fn new(file: &Arc<MappedFile>, begin: usize, end: usize) -> Option<Mapped<T>> {
        let bytes = file.bytes().get(begin..end)?;
        if cfg!(target_endian = "big") || bytemuck::try_cast_slice::<u8, T>(bytes).is_err() {
            return None;
        }
        Some(Mapped {
            file: Arc::clone(file),
            begin,
            end,
            of: PhantomData,
        })
    }

    /// The numbers.
    pub fn as_slice(&self) -> &[T] {
        // Infallible: `new` checked the range and its alignment, and the
        // mapping does not move.
        self.file
            .bytes()
            .get(self.begin..self.end)
            .and_then(|b| bytemuck::try_cast_slice(b).ok())
            .unwrap_or(&[])
    }
}

impl<T> Clone for Mapped<T> {
    fn clone(&self) -> Self {
        Mapped {
            file: Arc::clone(&self.file),
            begin: self.begin,
            end: self.end,
            of: PhantomData,
        }
    }
}

impl<T> fmt::Debug for Mapped<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "Mapped({} bytes at {})",
            self.end - self.begin,
            self.begin
        )
    }
}
