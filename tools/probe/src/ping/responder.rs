//! The responder (hidden subcommand `ping-responder`): echoes every transport in order.

use super::ports::IoxPorts;
use super::sockets::*;
use super::*;

/// The responder side (hidden subcommand `ping-responder`): echoes until each transport's stop
/// message, in [`TRANSPORTS`] order, then exits. Expects the stream socket on fd [`STREAM_FD`]
/// and the datagram socket on fd [`DGRAM_FD`].
pub fn respond(
    ns: &Namespace,
    payload: usize,
    fifo: Option<u8>,
    cpu: Option<usize>,
    skip_busy: bool,
) -> anyhow::Result<()> {
    let cap = capacity_for(payload);
    macro_rules! dispatch {
        ($($n:literal),*) => {
            match cap {
                $( $n => respond_n::<$n>(ns, payload, fifo, cpu, skip_busy), )*
                _ => bail!("no capacity for payload {payload}"),
            }
        };
    }
    dispatch!(
        64, 128, 256, 512, 1024, 2048, 4096, 8192, 16384, 32768, 65536
    )
}

pub(super) fn respond_n<const N: usize>(
    ns: &Namespace,
    payload: usize,
    fifo: Option<u8>,
    cpu: Option<usize>,
    skip_busy: bool,
) -> anyhow::Result<()> {
    install_stop_handlers();
    // SAFETY: the initiator placed the sockets on these descriptors for us alone.
    let (mut stream, dgram) = unsafe {
        (
            UnixStream::from_raw_fd(STREAM_FD),
            UnixDatagram::from_raw_fd(DGRAM_FD),
        )
    };
    stream.set_read_timeout(Some(Duration::from_millis(100)))?;
    dgram.set_read_timeout(Some(Duration::from_millis(100)))?;
    let ports = IoxPorts::<N>::open(ns, false).context("opening the pong services")?;
    let _rt = rt_apply(fifo, cpu)?;
    stream.write_all(b"R").context("signalling ready")?;

    for (_, mode) in IOX_MODES {
        let event = mode != Mode::Busy;
        if !event && skip_busy {
            continue;
        }
        loop {
            let Some(ping) = ports.recv(mode, PATIENCE)? else {
                bail!("no ping within {PATIENCE:?} (or stopped)");
            };
            ports.send(&ping, event)?;
            if ping.flags & STOP != 0 {
                break;
            }
        }
    }
    let len = HEADER_BYTES + payload;
    let mut buf = vec![0u8; len.max(HEADER_BYTES + 1)];
    loop {
        if !read_full(&mut stream, &mut buf[..len], PATIENCE)? {
            bail!("uds_stream: no ping within {PATIENCE:?} (or stopped)");
        }
        stream.write_all(&buf[..len]).context("uds_stream: write")?;
        if header_of(&buf).1 & STOP != 0 {
            break;
        }
    }
    loop {
        let n = recv_dgram(&dgram, &mut buf, PATIENCE)?
            .with_context(|| format!("uds_dgram: no ping within {PATIENCE:?} (or stopped)"))?;
        dgram.send(&buf[..n]).context("uds_dgram: send")?;
        if header_of(&buf).1 & STOP != 0 {
            break;
        }
    }
    Ok(())
}
