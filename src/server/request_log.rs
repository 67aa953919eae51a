//! The log of `fechner serve`, and the per-request line written into it
//! without the cost of a formatted event.
//!
//! Every line goes to stderr through one [`Sink`]. The per-request lines
//! (target [`REQUEST_LOG_TARGET`]) are written by hand, in the layout the
//! subscriber gives its own lines (text or JSON, the same fields), into one
//! of [`SHARDS`] buffers, picked by the writing thread (so that two worker
//! threads do not share a lock or a cache line for every line); a thread of
//! the sink writes every buffer out every [`FLUSH_INTERVAL`], or at once when
//! one holds [`FLUSH_BYTES`]: a request never waits for the log's writer.
//! Every other line is written at once, after what the buffers hold. Within
//! one flush the lines of one buffer keep their order; lines of different
//! worker threads may leave out of timestamp order by up to the flush
//! interval (their timestamps tell the order).
//!
//! When the writer cannot keep up (a slow pipe or disk), a buffer stops at
//! its limit ([`BUFFER_BYTES`] in all) and the request lines past it are
//! dropped, counted in `fechner_log_lines_dropped_total` (see [`dropped`])
//! and reported by a warning line once the writer takes lines again; lines
//! that fail to be written (stderr closed) are counted the same way.
//! Nothing is lost without a count. The buffers are written out on shutdown
//! ([`flush`]).
//!
//! Whether request lines are logged follows `RUST_LOG` as for any event
//! (`fechner::request=warn` drops them); with the sink installed it is asked
//! once, at the first request, since the filter does not change while the
//! process runs.
//!

/// Target of the per-request log line: `RUST_LOG=info,fechner::request=warn`
/// keeps the other logs and drops these.
pub const REQUEST_LOG_TARGET: &str = "fechner::request";
use std::io::Write;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, OnceLock};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// Longest a request line waits in the buffer.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(50);

/// Bytes in one buffer at which the writer thread is woken at once.
pub const FLUSH_BYTES: usize = 32 << 10;

/// Most bytes the buffers hold in all; request lines past a buffer's share
/// are dropped and counted.
pub const BUFFER_BYTES: usize = 4 << 20;

/// Buffers of request lines: a writing thread keeps to one (see
/// [`crate::shard::slot`]).
pub const SHARDS: usize = crate::shard::SHARDS;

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

/// One buffer, on cache lines of its own.
#[derive(Debug, Default)]
#[repr(align(128))]
struct Shard(Mutex<Pending>);

struct Shared {
    shards: [Shard; SHARDS],
    /// Set by a buffer that crossed [`FLUSH_BYTES`], under `wake`'s lock.
    full: Mutex<bool>,
    wake: Condvar,
    /// The writer; held while writing, so that lines leave in order.
    out: Mutex<Box<dyn Write + Send>>,
    layout: Layout,
    /// Most bytes of one buffer.
    limit: usize,
    /// Whether `RUST_LOG` lets request lines through: 0 not yet asked, 1 yes, 2 no.
    enabled: AtomicU8,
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
    /// A sink writing to `out`, holding at most `limit` bytes of request
    /// lines in all ([`SHARDS`] buffers of `limit / SHARDS`), with its writer
    /// thread started.
    pub fn new(out: Box<dyn Write + Send>, layout: Layout, limit: usize) -> Sink {
        let sink = Sink(Arc::new(Shared {
            shards: Default::default(),
            full: Mutex::new(false),
            wake: Condvar::new(),
            out: Mutex::new(out),
            layout,
            limit: limit / SHARDS,
            enabled: AtomicU8::new(0),
        }));
        let writer = sink.clone();
        let started = std::thread::Builder::new()
            .name("fechner-log".into())
            .spawn(move || loop {
                writer.wait_for_lines();
                writer.flush();
            });
        // Without its thread, request lines wait for the next other line or
        // for shutdown; the buffers' limit still holds.
        drop(started);
        sink
    }

    fn wait_for_lines(&self) {
        let full = lock(&self.0.full);
        let _unused = self
            .0
            .wake
            .wait_timeout_while(full, FLUSH_INTERVAL, |full| !*full)
            .map(|(mut full, _)| *full = false);
    }

    /// Whether request lines are logged (asked of `tracing` once).
    fn enabled(&self) -> bool {
        match self.0.enabled.load(Ordering::Relaxed) {
            1 => true,
            2 => false,
            _ => {
                let on = tracing::enabled!(target: REQUEST_LOG_TARGET, tracing::Level::INFO);
                self.0
                    .enabled
                    .store(if on { 1 } else { 2 }, Ordering::Relaxed);
                on
            }
        }
    }

    /// Appends one request line, which `write` lays out (ending in a
    /// newline, at most `bound` bytes), to the writing thread's buffer, in
    /// place; drops and counts it when that buffer is full.
    fn push_with(&self, bound: usize, write: impl FnOnce(&mut Vec<u8>)) {
        let shard = &self.0.shards[crate::shard::slot()];
        let mut p = lock(&shard.0);
        let before = p.buf.len();
        if before + bound > self.0.limit {
            // Room is not sure: lay the line out apart, then see.
            let mut line = Vec::with_capacity(bound);
            write(&mut line);
            drop(p);
            return self.push(&line);
        }
        write(&mut p.buf);
        p.lines += 1;
        self.crossed(before, p.buf.len());
    }

    /// Appends one request line (ending in a newline) to the writing
    /// thread's buffer; drops and counts it when that buffer is full.
    pub fn push(&self, line: &[u8]) {
        let shard = &self.0.shards[crate::shard::slot()];
        let mut p = lock(&shard.0);
        if p.buf.len() + line.len() > self.0.limit {
            p.unreported += 1;
            DROPPED.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let before = p.buf.len();
        p.buf.extend_from_slice(line);
        p.lines += 1;
        self.crossed(before, p.buf.len());
    }

    /// Wakes the writer once, when a buffer crosses the mark: a wake-up is
    /// a system call, not to be paid on every line while the writer runs.
    fn crossed(&self, before: usize, after: usize) {
        if before < FLUSH_BYTES && after >= FLUSH_BYTES {
            *lock(&self.0.full) = true;
            self.0.wake.notify_one();
        }
    }

    /// Writes what the buffers hold, then `then` (another line, may be empty).
    fn write_out(&self, then: &[u8]) -> std::io::Result<()> {
        let mut out = lock(&self.0.out);
        let mut unreported = 0;
        for shard in &self.0.shards {
            let (buf, lines) = {
                let mut p = lock(&shard.0);
                unreported += std::mem::take(&mut p.unreported);
                if p.buf.is_empty() {
                    continue;
                }
                (std::mem::take(&mut p.buf), std::mem::take(&mut p.lines))
            };
            if out.write_all(&buf).is_err() {
                DROPPED.fetch_add(lines, Ordering::Relaxed);
            }
            // Keep the buffer's allocation for the next lines.
            let mut p = lock(&shard.0);
            if p.buf.is_empty() {
                let mut buf = buf;
                buf.clear();
                p.buf = buf;
            }
        }
        if unreported > 0 {
            let notice = format!(
                "{unreported} request log lines dropped: the log's writer could not keep up \
                 (fechner_log_lines_dropped_total counts them all)"
            );
            let mut line = Vec::new();
            self.line(&mut line, "WARN", "fechner::log", &notice);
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
        written
    }

    /// Writes out the buffered request lines.
    pub fn flush(&self) {
        let _ = self.write_out(&[]);
    }

    /// One line into `out`: `message`, without fields (the sink's own notices).
    fn line(&self, out: &mut Vec<u8>, level: &str, target: &str, message: &str) {
        let now = since_epoch();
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
            }
            Layout::Json => {
                out.extend_from_slice(b"{\"timestamp\":\"");
                write_timestamp(out, now);
                out.extend_from_slice(b"\",\"level\":\"");
                out.extend_from_slice(level.as_bytes());
                out.extend_from_slice(b"\",\"fields\":{\"message\":");
                json_string(out, message);
                out.extend_from_slice(b"},\"target\":");
                json_string(out, target);
                out.push(b'}');
            }
        }
        out.push(b'\n');
    }

    /// The line of one answered request into `out`, in the layout of
    /// [`Sink::line`] with the fields `request_id`, `method`, `route`,
    /// `status` and `latency_ms` (text: strings quoted as `{:?}` quotes them;
    /// JSON: under `"fields"`). Written piece by piece, the fixed pieces as
    /// literals: the line costs a few hundred instructions.
    fn request_line(&self, out: &mut Vec<u8>, r: &RequestLine<'_>) {
        let now = since_epoch();
        match self.0.layout {
            Layout::Text => {
                write_timestamp(out, now);
                out.extend_from_slice(b"  INFO fechner::request: answered request_id=");
                r.request_id.write(out, Layout::Text);
                out.extend_from_slice(b" method=");
                out.extend_from_slice(r.method.as_bytes());
                out.extend_from_slice(b" route=");
                r.route.write(out, Layout::Text);
                out.extend_from_slice(b" status=");
                push_status(out, r.status);
                out.extend_from_slice(b" latency_ms=");
                push_millis(out, r.latency);
            }
            Layout::Json => {
                out.extend_from_slice(b"{\"timestamp\":\"");
                write_timestamp(out, now);
                out.extend_from_slice(
                    b"\",\"level\":\"INFO\",\"fields\":{\"message\":\"answered\",\"request_id\":",
                );
                r.request_id.write(out, Layout::Json);
                out.extend_from_slice(b",\"method\":");
                json_string(out, r.method);
                out.extend_from_slice(b",\"route\":");
                r.route.write(out, Layout::Json);
                out.extend_from_slice(b",\"status\":");
                push_status(out, r.status);
                out.extend_from_slice(b",\"latency_ms\":");
                push_millis(out, r.latency);
                out.extend_from_slice(b"},\"target\":\"fechner::request\"}");
            }
        }
        out.push(b'\n');
    }
}

/// A string field (the request id, the route) as the line is given it.
#[derive(Debug, Clone, Copy)]
pub enum Logged<'a> {
    /// Printable ASCII with nothing to escape (the service's own ids and
    /// route names, checked where they are made): written as it is.
    Plain(&'a [u8]),
    /// Any text (a client's id): escaped as the layout escapes strings.
    Text(&'a str),
}

impl Logged<'_> {
    fn len(&self) -> usize {
        match self {
            Logged::Plain(b) => b.len(),
            Logged::Text(s) => s.len(),
        }
    }

    fn write(&self, out: &mut Vec<u8>, layout: Layout) {
        match (self, layout) {
            (Logged::Plain(b), _) => {
                out.push(b'"');
                out.extend_from_slice(b);
                out.push(b'"');
            }
            (Logged::Text(s), Layout::Text) => text_string(out, s),
            (Logged::Text(s), Layout::Json) => json_string(out, s),
        }
    }
}

/// The fields of one request's line.
#[derive(Debug, Clone, Copy)]
struct RequestLine<'a> {
    request_id: Logged<'a>,
    method: &'a str,
    route: Logged<'a>,
    status: u16,
    latency: Duration,
}

impl RequestLine<'_> {
    /// More bytes than the line can take in either layout: a character is
    /// escaped into at most 10 (`\u{10ffff}`), and the rest is under 200.
    fn bound(&self) -> usize {
        200 + 10 * (self.request_id.len() + self.method.len() + self.route.len())
    }
}

fn since_epoch() -> Duration {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
}

/// Whether `s` is printable ASCII with nothing to escape (ids, routes):
/// written as it is, in either layout. (A fold rather than `all`: no early
/// exit, so it vectorizes.)
pub fn plain(s: &str) -> bool {
    s.bytes().fold(true, |plain, b| {
        plain & matches!(b, b' '..=b'~') & (b != b'"') & (b != b'\\')
    })
}

/// A string quoted as `{:?}` quotes it.
fn text_string(out: &mut Vec<u8>, s: &str) {
    if plain(s) {
        out.push(b'"');
        out.extend_from_slice(s.as_bytes());
        out.push(b'"');
    } else {
        let _ = write!(out, "{s:?}");
    }
}

/// Two decimal digits of each number below 100.
const PAIRS: [[u8; 2]; 100] = {
    let mut t = [[0u8; 2]; 100];
    let mut i = 0;
    while i < 100 {
        t[i] = [b'0' + (i / 10) as u8, b'0' + (i % 10) as u8];
        i += 1;
    }
    t
};

/// `n` (below a million) in six digits.
fn push_six(out: &mut Vec<u8>, n: u32) {
    let n = n % 1_000_000;
    let [a, b, c] = [n / 10_000, n / 100 % 100, n % 100].map(|d| PAIRS[d as usize]);
    out.extend_from_slice(&[a[0], a[1], b[0], b[1], c[0], c[1]]);
}

/// A status code (three digits).
fn push_status(out: &mut Vec<u8>, status: u16) {
    if (100..1000).contains(&status) {
        let [a, b] = PAIRS[usize::from(status % 100)];
        out.extend_from_slice(&[b'0' + (status / 100) as u8, a, b]);
    } else {
        push_uint(out, u64::from(status), 1);
    }
}

/// A duration in milliseconds, to the nanosecond.
fn push_millis(out: &mut Vec<u8>, d: Duration) {
    let nanos = u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
    let millis = nanos / 1_000_000;
    if millis < 10 {
        out.extend_from_slice(&[b'0' + millis as u8, b'.']);
    } else {
        push_uint(out, millis, 1);
        out.push(b'.');
    }
    push_six(out, (nanos % 1_000_000) as u32);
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

/// A JSON string (as serde_json writes it: what [`plain`] admits needs no escape).
fn json_string(out: &mut Vec<u8>, s: &str) {
    if plain(s) {
        out.push(b'"');
        out.extend_from_slice(s.as_bytes());
        out.push(b'"');
    } else {
        // Writing a string into a Vec cannot fail.
        let _infallible = serde_json::to_writer(&mut *out, s);
    }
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
    push_six(out, since_epoch.subsec_micros());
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
pub fn answered(
    request_id: Logged<'_>,
    method: &str,
    route: Logged<'_>,
    status: u16,
    latency: Duration,
) {
    match SINK.get() {
        Some(sink) => {
            if sink.enabled() {
                let line = RequestLine {
                    request_id,
                    method,
                    route,
                    status,
                    latency,
                };
                sink.push_with(line.bound(), |out| sink.request_line(out, &line));
            }
        }
        None => tracing::info!(
            target: REQUEST_LOG_TARGET,
            request_id = match request_id {
                Logged::Plain(b) => std::str::from_utf8(b).unwrap_or(""),
                Logged::Text(s) => s,
            },
            method,
            route = match route {
                Logged::Plain(b) => std::str::from_utf8(b).unwrap_or(""),
                Logged::Text(s) => s,
            },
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
        let r = RequestLine {
            request_id: Logged::Text(id),
            method: "GET",
            route: Logged::Text("/healthz"),
            status: 200,
            latency: Duration::from_nanos(1_234_567),
        };
        sink.request_line(&mut line, &r);
        assert!(line.len() <= r.bound());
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

        // The service's own ids as they are; latencies past 10 ms in full.
        for (sink, expected) in [
            (&text, " request_id=\"00ff\" method=POST route=\"/v1/decide\" status=503 latency_ms=12345.000678\n"),
            (&json, ",\"request_id\":\"00ff\",\"method\":\"POST\",\"route\":\"/v1/decide\",\"status\":503,\"latency_ms\":12345.000678},\"target\":\"fechner::request\"}\n"),
        ] {
            let mut line = Vec::new();
            sink.request_line(
                &mut line,
                &RequestLine {
                    request_id: Logged::Plain(b"00ff"),
                    method: "POST",
                    route: Logged::Plain(b"/v1/decide"),
                    status: 503,
                    latency: Duration::from_nanos(12_345_000_678),
                },
            );
            let line = String::from_utf8(line).unwrap_or_default();
            assert!(line.ends_with(expected), "{line}");
        }
    }

    /// Strings written without serde_json are written as it writes them.
    #[test]
    fn json_strings_as_serde_writes_them() {
        for s in [
            "",
            "x",
            "/v1/libraries/{id}",
            "a b~",
            "\u{7f}",
            "é",
            "a\"b",
            "\\",
            "\n\t",
        ] {
            let mut out = Vec::new();
            json_string(&mut out, s);
            assert_eq!(out, serde_json::to_vec(s).unwrap_or_default(), "{s:?}");
        }
        let mut out = Vec::new();
        for n in [0, 7, 123_456, 999_999] {
            push_six(&mut out, n);
        }
        push_status(&mut out, 404);
        assert_eq!(out, b"000000000007123456999999404");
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
        let sink = Sink::new(Box::new(out.clone()), Layout::Json, 600 * SHARDS);
        let before = dropped();
        // Hold the writer, as a stuck pipe would.
        let held = lock(&sink.0.out);
        for i in 0..10 {
            sink.push(&request_line(&sink, &i.to_string()));
        }
        let kept: u64 = sink.0.shards.iter().map(|s| lock(&s.0).lines).sum();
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
