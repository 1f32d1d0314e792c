//! One link to the instrument over any `AsyncRead + AsyncWrite`: line framing, queries with
//! timeouts, and the distinction between "no answer", "garbled answer" and "link gone".

use std::io;
use std::time::Duration;

use bytes::{BufMut, BytesMut};
use futures::{SinkExt, StreamExt};
use tokio::io::{AsyncRead, AsyncWrite};
use tokio_util::codec::{Decoder, Encoder, Framed};

use super::protocol::{Idn, Query, MAX_LINE};

/// One received line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Line {
    /// A printable ASCII line (CR LF and LF endings removed).
    Text(String),
    /// A line with bytes that are not printable ASCII: line noise.
    Garbled,
    /// A line longer than [`MAX_LINE`], discarded.
    Overlong,
}

/// LF-delimited lines with a maximum length.
///
/// Written here instead of using `tokio_util::codec::LinesCodec`: that codec reports a non-UTF-8
/// or overlong line as a stream error, after which `Framed` yields `None` once — which reads
/// exactly like the EOF of a disconnected port. On a serial line, noise is routine and must
/// stay distinguishable from a lost link, so bad lines are items here, never errors.
#[derive(Debug, Default)]
pub struct LineCodec {
    discarding: bool,
}

impl Decoder for LineCodec {
    type Item = Line;
    type Error = io::Error;

    fn decode(&mut self, buf: &mut BytesMut) -> io::Result<Option<Line>> {
        loop {
            let Some(nl) = buf.iter().position(|&b| b == b'\n') else {
                if buf.len() >= MAX_LINE {
                    buf.clear();
                    self.discarding = true;
                }
                return Ok(None);
            };
            let mut line = buf.split_to(nl + 1);
            line.truncate(nl);
            if std::mem::take(&mut self.discarding) {
                return Ok(Some(Line::Overlong));
            }
            if line.last() == Some(&b'\r') {
                line.truncate(line.len() - 1);
            }
            if line.is_empty() {
                continue;
            }
            if line
                .iter()
                .all(|&b| b == b'\t' || (0x20..0x7f).contains(&b))
            {
                let text = String::from_utf8(line.to_vec()).expect("ASCII");
                return Ok(Some(Line::Text(text)));
            }
            return Ok(Some(Line::Garbled));
        }
    }
}

impl Encoder<&str> for LineCodec {
    type Error = io::Error;

    fn encode(&mut self, line: &str, dst: &mut BytesMut) -> io::Result<()> {
        if line.len() + 1 > MAX_LINE || line.contains('\n') {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                "command too long or multi-line",
            ));
        }
        dst.reserve(line.len() + 1);
        dst.put_slice(line.as_bytes());
        dst.put_u8(b'\n');
        Ok(())
    }
}

/// Why a query got no usable answer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LinkError {
    /// No reply in time.
    #[error("no reply within {0:?}")]
    Timeout(Duration),
    /// A reply arrived but was line noise.
    #[error("garbled reply")]
    Garbled,
    /// The port is gone (EOF, EIO, hang-up), with the system's error.
    #[error("link lost: {0}")]
    Disconnected(#[source] io::Error),
    /// The line cannot be sent at all (too long, or several lines): a host bug, which neither
    /// a retry nor a reconnect can cure.
    #[error("cannot send '{0}': longer than the protocol's {MAX_LINE} bytes or multi-line")]
    Unsendable(String),
}

fn classify(e: io::Error) -> LinkError {
    LinkError::Disconnected(e)
}

/// The end of the stream: the other side closed the link.
fn ended() -> LinkError {
    LinkError::Disconnected(io::Error::new(
        io::ErrorKind::UnexpectedEof,
        "end of stream",
    ))
}

/// A framed link.
pub struct Connection<T> {
    framed: Framed<T, LineCodec>,
    unsolicited: u64,
    heard: u64,
}

impl<T: AsyncRead + AsyncWrite + Unpin> Connection<T> {
    /// Wraps a stream.
    pub fn new(io: T) -> Self {
        Connection {
            framed: Framed::new(io, LineCodec::default()),
            unsolicited: 0,
            heard: 0,
        }
    }

    /// Lines received so far that answered no query (drained before a query was sent): each
    /// one means the device sent more lines than it was asked for, so a reply read since the
    /// previous count may not be the one it was taken for.
    pub fn unsolicited(&self) -> u64 {
        self.unsolicited
    }

    /// Lines received so far, of any kind (noise and overlong lines included): unchanged over
    /// a query and its resynchronisation means the device said nothing at all.
    pub fn heard(&self) -> u64 {
        self.heard
    }

    /// The next frame, counted in [`Connection::heard`].
    async fn next_frame(&mut self) -> Option<io::Result<Line>> {
        let f = self.framed.next().await;
        if matches!(f, Some(Ok(_))) {
            self.heard += 1;
        }
        f
    }

    /// Sends one command line.
    pub async fn send(&mut self, line: &str) -> Result<(), LinkError> {
        tracing::trace!(target: "gonio::wire", "> {line}");
        // The encoder refuses a line the protocol cannot carry before anything is written;
        // that is the host's error, not the link's.
        if line.len() + 1 > MAX_LINE || line.contains('\n') {
            return Err(LinkError::Unsendable(line.chars().take(60).collect()));
        }
        self.framed.send(line).await.map_err(classify)
    }

    /// Discards lines that arrived unasked (late replies after a timeout), without waiting.
    pub async fn drain(&mut self) -> Result<usize, LinkError> {
        let mut n = 0;
        loop {
            match tokio::time::timeout(Duration::ZERO, self.next_frame()).await {
                Err(_) => return Ok(n),
                Ok(Some(Ok(_))) => n += 1,
                Ok(Some(Err(e))) => return Err(classify(e)),
                Ok(None) => return Err(ended()),
            }
        }
    }

    /// Re-aligns queries and replies after a timeout: a late reply to the timed-out query (or
    /// to its retries) could otherwise be read as the reply to the next one. Sends `*IDN?` and
    /// discards every line until one that `is_identity` accepts; the device answers in order,
    /// so nothing older can follow it.
    pub async fn resync(
        &mut self,
        is_identity: impl Fn(&str) -> bool,
        wait: Duration,
    ) -> Result<usize, LinkError> {
        self.send(Idn::TEXT).await?;
        let deadline = tokio::time::Instant::now() + wait;
        let mut discarded = 0;
        loop {
            match tokio::time::timeout_at(deadline, self.next_frame()).await {
                Err(_) => return Err(LinkError::Timeout(wait)),
                Ok(None) => return Err(ended()),
                Ok(Some(Err(e))) => return Err(classify(e)),
                Ok(Some(Ok(Line::Text(t)))) if is_identity(&t) => return Ok(discarded),
                Ok(Some(Ok(_))) => {
                    discarded += 1;
                    self.unsolicited += 1;
                }
            }
        }
    }

    /// Sends a query and waits up to `wait` for its one reply line.
    pub async fn query(&mut self, line: &str, wait: Duration) -> Result<String, LinkError> {
        let stale = self.drain().await?;
        if stale > 0 {
            self.unsolicited += stale as u64;
            tracing::debug!("discarded {stale} unsolicited line(s) before '{line}'");
        }
        self.send(line).await?;
        match tokio::time::timeout(wait, self.next_frame()).await {
            Err(_) => Err(LinkError::Timeout(wait)),
            Ok(None) => Err(ended()),
            Ok(Some(Err(e))) => Err(classify(e)),
            Ok(Some(Ok(Line::Text(t)))) => {
                tracing::trace!(target: "gonio::wire", "< {t}");
                Ok(t)
            }
            Ok(Some(Ok(_))) => Err(LinkError::Garbled),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codec_keeps_going_after_noise() {
        let mut c = LineCodec::default();
        let mut b = BytesMut::from(&b"ok\r\n\xff\xfe\n\nnext\n"[..]);
        assert_eq!(c.decode(&mut b).unwrap(), Some(Line::Text("ok".into())));
        assert_eq!(c.decode(&mut b).unwrap(), Some(Line::Garbled));
        assert_eq!(c.decode(&mut b).unwrap(), Some(Line::Text("next".into())));
        assert_eq!(c.decode(&mut b).unwrap(), None);
        let mut long = BytesMut::from(&vec![b'a'; 300][..]);
        assert_eq!(c.decode(&mut long).unwrap(), None);
        long.extend_from_slice(b"aaa\nfine\n");
        assert_eq!(c.decode(&mut long).unwrap(), Some(Line::Overlong));
        assert_eq!(
            c.decode(&mut long).unwrap(),
            Some(Line::Text("fine".into()))
        );
    }

    #[tokio::test]
    async fn query_times_out_and_sees_eof() {
        let (a, b) = tokio::io::duplex(1024);
        let mut conn = Connection::new(a);
        let err = conn
            .query("*IDN?", Duration::from_millis(20))
            .await
            .unwrap_err();
        assert!(matches!(err, LinkError::Timeout(_)));
        let err = conn.send(&"x".repeat(300)).await.unwrap_err();
        assert!(matches!(err, LinkError::Unsendable(_)), "{err}");
        drop(b);
        let err = conn
            .query("*IDN?", Duration::from_millis(20))
            .await
            .unwrap_err();
        assert!(matches!(err, LinkError::Disconnected(_)), "{err}");
    }
}
