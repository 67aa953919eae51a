//! Raw TCP for requests a client library will not send: partial bodies,
//! broken framing. Only the `net` feature of tokio is needed.

use std::io;
use tokio::net::TcpStream;

/// Writes all of `buf`.
pub async fn write_all(s: &TcpStream, mut buf: &[u8]) -> io::Result<()> {
    while !buf.is_empty() {
        s.writable().await?;
        match s.try_write(buf) {
            Ok(n) => buf = &buf[n..],
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => continue,
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// Reads what is there (0 at the end of the stream).
pub async fn read_some(s: &TcpStream, buf: &mut [u8]) -> io::Result<usize> {
    loop {
        s.readable().await?;
        match s.try_read(buf) {
            Ok(n) => return Ok(n),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => continue,
            Err(e) => return Err(e),
        }
    }
}

/// Reads to the end of the stream.
pub async fn read_to_end(s: &TcpStream, out: &mut Vec<u8>) -> io::Result<()> {
    let mut chunk = [0u8; 8192];
    loop {
        let n = read_some(s, &mut chunk).await?;
        if n == 0 {
            return Ok(());
        }
        out.extend_from_slice(&chunk[..n]);
    }
}

/// Closes the writing side (the peer reads the end of the stream), keeps
/// the reading side.
pub fn shutdown_write(s: TcpStream) -> io::Result<TcpStream> {
    let std = s.into_std()?;
    std.shutdown(std::net::Shutdown::Write)?;
    TcpStream::from_std(std)
}
