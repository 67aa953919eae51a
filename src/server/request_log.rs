//! The log of `fechner serve`, and the per-request line written into it
//! without the cost of a formatted event.
//!
//! Every line goes to stderr through one [`Sink`]. The per-request lines
//! (target [`REQUEST_LOG_TARGET`]) are written by hand, in the layout the
//! subscriber gives its own lines (text or JSON, the same fields), into a
//! buffer that a thread of the sink writes out every
//! [`FLUSH_INTERVAL`] or when it holds [`FLUSH_BYTES`]: a request never
//! waits for the log's writer. Every other line is written at once, after
//! what the buffer holds, so that lines stay in order.
//!
//! When the writer cannot keep up (a slow pipe or disk), the buffer stops at
//! [`BUFFER_BYTES`] and the request lines past it are dropped, counted in
//! `fechner_log_lines_dropped_total` (see [`dropped`]) and reported by a
//! warning line once the writer takes lines again; lines that fail to be
//! written (stderr closed) are counted the same way. Nothing is lost
//! without a count. The buffer is written out on shutdown ([`flush`]).
//!
//! Whether request lines are logged follows `RUST_LOG` as for any event
//! (`fechner::request=warn` drops them).
//!

/// Target of the per-request log line: `RUST_LOG=info,fechner::request=warn`
/// keeps the other logs and drops these.
pub const REQUEST_LOG_TARGET: &str = "fechner::request";
use std::io::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, OnceLock};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// Longest a request line waits in the buffer.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(50);

/// Bytes in the buffer at which the writer thread is woken at once.
pub const FLUSH_BYTES: usize = 32 << 10;

/// Most bytes the buffer holds; request lines past it are dropped and counted.
pub const BUFFER_BYTES: usize = 4 << 20;

/// How lines are laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// `timestamp  LEVEL target: message key=value…`.
    Text,
    /// One JSON object per line: timestamp, level, fields, target.
    Json,
}

static DROPPED: AtomicU64 = AtomicU64::new(0);
static SINK: OnceLock<Sink> = OnceLock::new();

/// Log lines dropped so far: the writer could not keep up, or failed.
pub fn dropped() -> u64 {
    DROPPED.load(Ordering::Relaxed)
}

#[derive(Debug, Default)]
struct Pending {
    buf: Vec<u8>,
    lines: u64,
    /// Dropped since the last warning.
    unreported: u64,
}

struct Shared {
    pending: Mutex<Pending>,
    wake: Condvar,
    /// The writer; held while writing, so that lines leave in order.
    out: Mutex<Box<dyn Write + Send>>,
    layout: Layout,
    limit: usize,
}

/// The buffered log writer (cheap to clone).
#[derive(Clone)]
pub struct Sink(Arc<Shared>);

impl std::fmt::Debug for Sink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sink")
            .field("layout", &self.0.layout)
            .finish_non_exhaustive()
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Sink {
    /// A sink writing to `out`, holding at most `limit` bytes of request lines,
    /// with its writer thread started.
    pub fn new(out: Box<dyn Write + Send>, layout: Layout, limit: usize) -> Sink {
        let sink = Sink(Arc::new(Shared {
            pending: Mutex::new(Pending::default()),
            wake: Condvar::new(),
            out: Mutex::new(out),
            layout,
            limit,
        }));
        let writer = sink.clone();
        let started = std::thread::Builder::new()
            .name("fechner-log".into())
            .spawn(move || loop {
                writer.wait_for_lines();
                writer.flush();
            });
        // Without its thread, request lines wait for the next other line or
        // for shutdown; the buffer's limit still holds.
        drop(started);
        sink
    }

    fn wait_for_lines(&self) {
        let pending = lock(&self.0.pending);
        let _unused = self
            .0
            .wake
            .wait_timeout_while(pending, FLUSH_INTERVAL, |p| p.buf.len() < FLUSH_BYTES)
            .map(|(guard, _)| drop(guard));
    }

    /// Appends one request line (ending in a newline); drops and counts it
    /// when the buffer is full.
    pub fn push(&self, line: &[u8]) {
        let mut p = lock(&self.0.pending);
        if p.buf.len() + line.len() > self.0.limit {
            p.unreported += 1;
            DROPPED.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let before = p.buf.len();
        p.buf.extend_from_slice(line);
        p.lines += 1;
        // Woken once, when the buffer crosses the mark: a wake-up is a
        // system call, not to be paid on every line while the writer runs.
        if before < FLUSH_BYTES && p.buf.len() >= FLUSH_BYTES {
            self.0.wake.notify_one();
        }
    }

    /// Writes what the buffer holds, then `then` (another line, may be empty).
    fn write_out(&self, then: &[u8]) -> std::io::Result<()> {
        let mut out = lock(&self.0.out);
        let (buf, lines, unreported) = {
            let mut p = lock(&self.0.pending);
            (
                std::mem::take(&mut p.buf),
                std::mem::take(&mut p.lines),
                std::mem::take(&mut p.unreported),
            )
        };
        if !buf.is_empty() && out.write_all(&buf).is_err() {
            DROPPED.fetch_add(lines, Ordering::Relaxed);
        }
        if unreported > 0 {
            let notice = format!(
                "{unreported} request log lines dropped: the log's writer could not keep up \
                 (fechner_log_lines_dropped_total counts them all)"
            );
            let mut line = Vec::new();
            self.line(&mut line, "WARN", "fechner::log", &notice, |_| {});
            let _ = out.write_all(&line);
        }
        let written = if then.is_empty() {
            Ok(())
        } else {
            out.write_all(then)
        };
        if written.is_err() {
            DROPPED.fetch_add(1, Ordering::Relaxed);
        }
        let _ = out.flush();
        drop(out);
        // Keep the buffer's allocation for the next lines.
        let mut p = lock(&self.0.pending);
        if p.buf.is_empty() {
            let mut buf = buf;
            buf.clear();
            p.buf = buf;
        }
        written
    }

    /// Writes out the buffered request lines.
    pub fn flush(&self) {
        let _ = self.write_out(&[]);
    }

    /// One line into `out`: `message` and the fields `fields` writes with a [`Fields`].
    fn line(
        &self,
        out: &mut Vec<u8>,
        level: &str,
        target: &str,
        message: &str,
        fields: impl FnOnce(&mut Fields<'_>),
    ) {
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default();
        match self.0.layout {
            Layout::Text => {
                write_timestamp(out, now);
                out.push(b' ');
                // The level right-aligned in five columns, as the subscriber does.
                out.resize(out.len() + 5usize.saturating_sub(level.len()), b' ');
                out.extend_from_slice(level.as_bytes());
                out.push(b' ');
                out.extend_from_slice(target.as_bytes());
                out.extend_from_slice(b": ");
                out.extend_from_slice(message.as_bytes());
                fields(&mut Fields {
                    out,
                    layout: Layout::Text,
                });
            }
            Layout::Json => {
                out.extend_from_slice(b"{\"timestamp\":\"");
                write_timestamp(out, now);
                out.extend_from_slice(b"\",\"level\":\"");
                out.extend_from_slice(level.as_bytes());
                out.extend_from_slice(b"\",\"fields\":{\"message\":");
                json_string(out, message);
                fields(&mut Fields {
                    out,
                    layout: Layout::Json,
                });
                out.extend_from_slice(b"},\"target\":");
                json_string(out, target);
                out.push(b'}');
            }
        }
        out.push(b'\n');
    }
}

/// Writes the fields of a line in its layout.
pub struct Fields<'a> {
    out: &'a mut Vec<u8>,
    layout: Layout,
}

impl Fields<'_> {
    fn key(&mut self, key: &str) {
        match self.layout {
            Layout::Text => {
                self.out.push(b' ');
                self.out.extend_from_slice(key.as_bytes());
                self.out.push(b'=');
            }
            Layout::Json => {
                self.out.extend_from_slice(b",\"");
                self.out.extend_from_slice(key.as_bytes());
                self.out.extend_from_slice(b"\":");
            }
        }
    }

    /// A string field, quoted (text: as `{:?}` quotes it; JSON: a JSON string).
    pub fn str(&mut self, key: &str, value: &str) {
        self.key(key);
        match self.layout {
            // Printable ASCII with nothing to escape (ids, routes) as it is.
            // (A fold rather than `all`: no early exit, so it vectorizes.)
            Layout::Text
                if value.bytes().fold(true, |plain, b| {
                    plain & matches!(b, b' '..=b'~') & (b != b'"') & (b != b'\\')
                }) =>
            {
                self.out.push(b'"');
                self.out.extend_from_slice(value.as_bytes());
                self.out.push(b'"');
            }
            Layout::Text => {
                let _ = write!(self.out, "{value:?}");
            }
            Layout::Json => json_string(self.out, value),
        }
    }

    /// A field written bare: a word of the text layout, a JSON string.
    pub fn word(&mut self, key: &str, value: &str) {
        self.key(key);
        match self.layout {
            Layout::Text => self.out.extend_from_slice(value.as_bytes()),
            Layout::Json => json_string(self.out, value),
        }
    }

    /// An integer field.
    pub fn uint(&mut self, key: &str, value: u64) {
        self.key(key);
        push_uint(self.out, value, 1);
    }

    /// A duration in milliseconds, to the nanosecond.
    pub fn millis(&mut self, key: &str, d: Duration) {
        self.key(key);
        let nanos = u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
        push_uint(self.out, nanos / 1_000_000, 1);
        self.out.push(b'.');
        push_uint(self.out, nanos % 1_000_000, 6);
    }
}

/// `n` in decimal, padded with zeros to `width` digits.
fn push_uint(out: &mut Vec<u8>, mut n: u64, width: usize) {
    let mut digits = [b'0'; 20];
    let mut i = digits.len();
    while n > 0 || i == digits.len() {
        i -= 1;
        digits[i] = b'0' + (n % 10) as u8;
        n /= 10;
    }
    let start = i.min(digits.len().saturating_sub(width));
    out.extend_from_slice(&digits[start..]);
}

fn json_string(out: &mut Vec<u8>, s: &str) {
    // Writing a string into a Vec cannot fail.
    let _infallible = serde_json::to_writer(&mut *out, s);
}

/// `2026-01-31T12:34:56.123456Z`, as the subscriber writes its timestamps.
/// The part up to the second is kept per thread, and written anew only when
/// the second changes.
fn write_timestamp(out: &mut Vec<u8>, since_epoch: Duration) {
    thread_local! {
        static SECOND: std::cell::Cell<(u64, [u8; 20])> = const { std::cell::Cell::new((u64::MAX, [0; 20])) };
    }
    let secs = since_epoch.as_secs();
    let (cached, mut prefix) = SECOND.get();
    if cached != secs {
        let mut buf = Vec::with_capacity(20);
        write_second(&mut buf, secs);
        prefix.copy_from_slice(&buf[..20]);
        SECOND.set((secs, prefix));
    }
    out.extend_from_slice(&prefix);
    push_uint(out, u64::from(since_epoch.subsec_micros()), 6);
    out.push(b'Z');
}

/// `2026-01-31T12:34:56.` for `secs` since the epoch.
fn write_second(out: &mut Vec<u8>, secs: u64) {
    let days = i64::try_from(secs / 86_400).unwrap_or(0);
    let rem = secs % 86_400;
    // Days to a civil date (proleptic Gregorian), after H. Hinnant.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    for (n, width, then) in [
        (year, 4, b'-'),
        (month, 2, b'-'),
        (day, 2, b'T'),
        ((rem / 3600) as i64, 2, b':'),
        ((rem / 60 % 60) as i64, 2, b':'),
        ((rem % 60) as i64, 2, b'.'),
    ] {
        push_uint(out, u64::try_from(n).unwrap_or(0), width);
        out.push(then);
    }
}

/// Installs `sink` as the one the request lines go to (the first one wins).
pub fn install(sink: Sink) {
    let _ = SINK.set(sink);
}

/// Writes out the buffered request lines (at shutdown).
pub fn flush() {
    if let Some(sink) = SINK.get() {
        sink.flush();
    }
}

/// Logs the line of one answered request, if `RUST_LOG` lets request lines
/// through: into the installed sink, else as an ordinary event.
pub fn answered(request_id: &str, method: &str, route: &str, status: u16, latency: Duration) {
    if !tracing::enabled!(target: REQUEST_LOG_TARGET, tracing::Level::INFO) {
        return;
    }
    match SINK.get() {
        Some(sink) => {
            thread_local! {
                static LINE: std::cell::RefCell<Vec<u8>> = std::cell::RefCell::new(Vec::with_capacity(256));
            }
            LINE.with_borrow_mut(|line| {
                line.clear();
                sink.line(line, "INFO", REQUEST_LOG_TARGET, "answered", |f| {
                    f.str("request_id", request_id);
                    f.word("method", method);
                    f.str("route", route);
                    f.uint("status", u64::from(status));
                    f.millis("latency_ms", latency);
                });
                sink.push(line);
            });
        }
        None => tracing::info!(
            target: REQUEST_LOG_TARGET,
            request_id,
            method,
            route,
            status,
            latency_ms = latency.as_secs_f64() * 1e3,
            "answered"
        ),
    }
}

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for Sink {
    type Writer = LineWriter<'a>;

    fn make_writer(&'a self) -> Self::Writer {
        LineWriter(self)
    }
}

/// Writes a line of the subscriber at once, after the buffered ones.
#[derive(Debug)]
pub struct LineWriter<'a>(&'a Sink);

impl Write for LineWriter<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.write_out(buf).map(|()| buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            lock(&self.0).extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    fn request_line(sink: &Sink, id: &str) -> Vec<u8> {
        let mut line = Vec::new();
        sink.line(&mut line, "INFO", REQUEST_LOG_TARGET, "answered", |f| {
            f.str("request_id", id);
            f.word("method", "GET");
            f.str("route", "/healthz");
            f.uint("status", 200);
            f.millis("latency_ms", Duration::from_nanos(1_234_567));
        });
        line
    }

    /// The JSON layout is one object with the subscriber's keys; the text
    /// layout quotes strings as the subscriber does.
    #[test]
    fn layouts() {
        let out = Shared::default();
        let json = Sink::new(Box::new(out.clone()), Layout::Json, 1 << 20);
        let line = request_line(&json, "a\"b");
        let v: serde_json::Value = serde_json::from_slice(&line).expect("one JSON object");
        assert_eq!(v["level"], "INFO");
        assert_eq!(v["target"], REQUEST_LOG_TARGET);
        assert_eq!(v["fields"]["message"], "answered");
        assert_eq!(v["fields"]["request_id"], "a\"b");
        assert_eq!(v["fields"]["status"], 200);
        assert_eq!(v["fields"]["latency_ms"], 1.234567);
        let ts = v["timestamp"].as_str().unwrap_or("");
        assert_eq!(ts.len(), "2026-01-31T12:34:56.123456Z".len(), "{ts}");

        let text = Sink::new(Box::new(out), Layout::Text, 1 << 20);
        let line = String::from_utf8(request_line(&text, "x")).unwrap_or_default();
        assert!(
            line.ends_with(
                "  INFO fechner::request: answered request_id=\"x\" method=GET \
                 route=\"/healthz\" status=200 latency_ms=1.234567\n"
            ),
            "{line}"
        );
        let line = String::from_utf8(request_line(&text, "a\"b\\")).unwrap_or_default();
        assert!(line.contains(r#" request_id="a\"b\\" "#), "{line}");
    }

    /// Integers padded to a width, and not cut below it.
    #[test]
    fn integers() {
        let mut out = Vec::new();
        for (n, w) in [(0, 1), (7, 6), (1_234_567, 6), (u64::MAX, 1)] {
            push_uint(&mut out, n, w);
            out.push(b' ');
        }
        assert_eq!(
            String::from_utf8(out).unwrap_or_default(),
            "0 000007 1234567 18446744073709551615 "
        );
    }

    /// Civil dates from the epoch, across a leap day and a century.
    #[test]
    fn timestamps() {
        let at = |secs: u64, micros: u64| {
            let mut out = Vec::new();
            write_timestamp(
                &mut out,
                Duration::from_secs(secs) + Duration::from_micros(micros),
            );
            String::from_utf8(out).unwrap_or_default()
        };
        assert_eq!(at(0, 0), "1970-01-01T00:00:00.000000Z");
        assert_eq!(at(951_782_400, 7), "2000-02-29T00:00:00.000007Z");
        assert_eq!(at(1_798_761_599, 999_999), "2026-12-31T23:59:59.999999Z");
    }

    /// Lines past the limit are dropped and counted, and a warning says so
    /// once the writer takes lines again; other lines follow the buffered ones.
    #[test]
    fn full_buffer_drops_and_counts() {
        let out = Shared::default();
        let sink = Sink::new(Box::new(out.clone()), Layout::Json, 600);
        let before = dropped();
        // Hold the writer, as a stuck pipe would.
        let held = lock(&sink.0.out);
        for i in 0..10 {
            sink.push(&request_line(&sink, &i.to_string()));
        }
        let kept = lock(&sink.0.pending).lines;
        assert!(kept > 0 && kept < 10, "{kept}");
        assert!(dropped() - before >= 10 - kept);
        drop(held);
        let mut w = LineWriter(&sink);
        let _ = w.write(b"{\"other\":1}\n");
        let text = String::from_utf8(lock(&out.0).clone()).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len() as u64, kept + 2, "{text}");
        assert!(lines[kept as usize].contains("lines dropped"), "{text}");
        assert_eq!(lines[kept as usize + 1], "{\"other\":1}");
        for l in &lines {
            assert!(serde_json::from_str::<serde_json::Value>(l).is_ok(), "{l}");
        }
    }
}
