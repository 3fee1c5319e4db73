//! Where an MCAP file is damaged: the byte offset of its first bad record.
//!
//! The `mcap` crate's readers report *what* is wrong (a bad CRC, an unexpected end of
//! file, an unknown channel) but not *where*; a user with a truncated or corrupted log
//! needs the offset, to know how much of the flight survived. This walks the file's
//! top-level records by their length prefixes (MCAP: 8 magic bytes, then records of
//! `opcode: u8, length: u64 LE, body`, then the magic again), parses each with
//! [`mcap::read::parse_record`], and reads every chunk with the crate's sans-io reader,
//! its CRC checked before any of its records is parsed and every record's length bounded
//! (a corrupted length inside a chunk otherwise makes the crate reserve it: an abort). Written here because no kept crate exposes the
//! offsets; the parsing itself is the `mcap` crate's.

use mcap::read::parse_record;
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// The first damaged place of an MCAP file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Byte offset of the damaged record (or of the missing or bad magic) from the file's start.
    pub offset: usize,
    /// What is wrong there.
    pub what: String,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "byte {}: {}", self.offset, self.what)
    }
}

const OP_FOOTER: u8 = 0x02;

/// Largest accepted ratio of a chunk's uncompressed to compressed size.
const MAX_EXPANSION: u64 = 256;

/// The first damaged record of `bytes`, or `None` when every record parses, every chunk
/// decompresses with its CRC, and the file ends with the magic right after its footer.
///
/// `Some` for: a missing or bad leading magic; a record running past the end (a
/// truncated file); a record that does not parse; a chunk that does not decompress, fails
/// its CRC or holds a bad record; a file that stops before its footer; bytes after the
/// closing magic (e.g. two logs concatenated: the second is not read by MCAP readers).
pub fn first_damage(bytes: &[u8]) -> Option<Damage> {
    first_damage_with(bytes, &mut |_, _| {})
}

/// One message seen by [`first_damage_with`].
#[derive(Debug, Clone, Copy)]
pub struct Seen<'a> {
    /// Its channel's topic (`None`: no channel record with its id came before it).
    pub topic: Option<&'a str>,
    /// Its channel id.
    pub channel_id: u16,
    /// Log time, ns.
    pub log_time: u64,
}

/// [`first_damage`], also handing every message record it parses (in chunks or not, in
/// file order, as `mcap::MessageStream` yields them) to `on_message` with its data: a
/// reader that needs the messages gets them from the same, single decompression of the
/// chunks (a chunk's CRC is checked before any of its messages is handed over; on damage,
/// the messages before the damaged record have been).
pub fn first_damage_with(bytes: &[u8], on_message: &mut dyn FnMut(Seen<'_>, &[u8])) -> Option<Damage> {
    let mut channels: std::collections::BTreeMap<u16, String> = std::collections::BTreeMap::new();
    let magic = mcap::MAGIC;
    let damage = |offset: usize, what: String| Some(Damage { offset, what });
    if bytes.len() < magic.len() || &bytes[..magic.len()] != magic {
        return damage(0, "no MCAP magic at the start (not an MCAP file)".into());
    }
    let mut pos = magic.len();
    loop {
        if pos == bytes.len() {
            return damage(pos, "the file ends before its footer (truncated)".into());
        }
        if bytes.len() - pos < 9 {
            return damage(
                pos,
                format!("{} bytes where a record header needs 9 (truncated)", bytes.len() - pos),
            );
        }
        let op = bytes[pos];
        let mut len8 = [0u8; 8];
        len8.copy_from_slice(&bytes[pos + 1..pos + 9]);
        let len = u64::from_le_bytes(len8);
        let body_start = pos + 9;
        let available = (bytes.len() - body_start) as u64;
        if len > available {
            return damage(
                pos,
                format!(
                    "record (opcode {op:#04x}) of {len} bytes runs past the end of the file ({available} left: truncated)"
                ),
            );
        }
        let body = &bytes[body_start..body_start + len as usize];
        match parse_record(op, body) {
            Err(e) => {
                return damage(
                    pos,
                    format!("record (opcode {op:#04x}, {len} bytes) does not parse: {e}"),
                );
            }
            Ok(Record::Chunk { header, data }) => {
                // Readers allocate `uncompressed_size` up front: a corrupted size aborts
                // the process (measured: "memory allocation of 6510615555426900520 bytes
                // failed" in mcap 0.26). LZ4 and zstd expand at most ~255× (LZ4's bound;
                // zstd's is similar for our data); stored chunks have their exact size.
                let n = data.len() as u64;
                let plausible = match header.compression.as_str() {
                    "" => header.uncompressed_size == n,
                    "lz4" | "zstd" => header.uncompressed_size <= n.saturating_mul(MAX_EXPANSION).max(1 << 16),
                    _ => false,
                };
                if !plausible {
                    return damage(
                        pos,
                        format!(
                            "chunk of {len} bytes: compression {:?} with an uncompressed size of {} bytes from {n} bytes (corrupted header)",
                            header.compression, header.uncompressed_size
                        ),
                    );
                }
                if let Err(e) = check_chunk(
                    &bytes[pos..body_start + len as usize],
                    header.uncompressed_size,
                    &mut channels,
                    on_message,
                ) {
                    return damage(pos, format!("chunk of {len} bytes: {e}"));
                }
            }
            Ok(Record::Channel(ch)) => {
                channels.insert(ch.id, ch.topic);
            }
            Ok(Record::Message { header, data }) => on_message(seen(&channels, &header), &data),
            Ok(_) => {}
        }
        pos = body_start + len as usize;
        if op == OP_FOOTER {
            let rest = &bytes[pos..];
            if rest.len() < magic.len() || &rest[..magic.len()] != magic {
                return damage(
                    pos,
                    "no MCAP magic after the footer (truncated or corrupted end)".into(),
                );
            }
            let end = pos + magic.len();
            if end != bytes.len() {
                return damage(
                    end,
                    format!(
                        "{} bytes after the closing magic (two logs concatenated?): MCAP readers stop at the first footer",
                        bytes.len() - end
                    ),
                );
            }
            return None;
        }
    }
}

fn seen<'a>(channels: &'a std::collections::BTreeMap<u16, String>, h: &mcap::records::MessageHeader) -> Seen<'a> {
    Seen {
        topic: channels.get(&h.channel_id).map(|t| t.as_str()),
        channel_id: h.channel_id,
        log_time: h.log_time,
    }
}

/// Decompresses one chunk record (`op, len, body`, no magic), checks its CRC before
/// parsing the records inside, each no longer than the chunk's uncompressed size; the
/// channels it defines go to `channels`, its messages to `on_message`.
fn check_chunk(
    record: &[u8],
    uncompressed: u64,
    channels: &mut std::collections::BTreeMap<u16, String>,
    on_message: &mut dyn FnMut(Seen<'_>, &[u8]),
) -> Result<(), String> {
    let limit = usize::try_from(uncompressed).unwrap_or(usize::MAX).max(record.len());
    let mut r = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    let mut rest = record;
    while let Some(event) = r.next_event() {
        match event.map_err(|e| e.to_string())? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(rest.len());
                r.insert(n).copy_from_slice(&rest[..n]);
                r.notify_read(n);
                rest = &rest[n..];
            }
            LinearReadEvent::Record { opcode, data } => {
                match parse_record(opcode, data)
                    .map_err(|e| format!("a record inside (opcode {opcode:#04x}) does not parse: {e}"))?
                {
                    Record::Channel(ch) => {
                        channels.insert(ch.id, ch.topic);
                    }
                    Record::Message { header, data } => on_message(seen(channels, &header), &data),
                    _ => {}
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log(n: u64) -> Vec<u8> {
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .chunk_size(Some(256))
            .create(std::io::Cursor::new(Vec::new()))
            .unwrap();
        let ch = w.add_channel(0, "/x", "json", &Default::default()).unwrap();
        for i in 0..n {
            let data = format!("{{\"i\": {i}}}");
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: i as u32,
                    log_time: i,
                    publish_time: i,
                },
                data.as_bytes(),
            )
            .unwrap();
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    }

    #[test]
    fn an_intact_file_has_no_damage_and_every_truncation_is_located() {
        let b = log(200);
        assert_eq!(first_damage(&b), None);
        for cut in (0..b.len()).step_by(7) {
            let d = first_damage(&b[..cut]).expect("a truncated file is damaged");
            assert!(d.offset <= cut, "cut {cut}: damage at {}", d.offset);
        }
        let mut two = b.clone();
        two.extend_from_slice(&b);
        assert_eq!(first_damage(&two).unwrap().offset, b.len());
        assert!(first_damage(b"not an mcap").unwrap().what.contains("magic"));
    }

    #[test]
    fn a_flipped_byte_inside_a_chunk_is_located_at_that_chunk() {
        let b = log(200);
        // Walk the records independently of first_damage: find each chunk's extent.
        let mut pos = 8;
        let mut chunks = Vec::new();
        while pos + 9 <= b.len() - 8 {
            let len = u64::from_le_bytes(b[pos + 1..pos + 9].try_into().unwrap()) as usize;
            if b[pos] == 0x06 {
                chunks.push((pos, pos + 9 + len));
            }
            pos += 9 + len;
        }
        assert!(chunks.len() > 3, "{} chunks", chunks.len());
        let (start, end) = chunks[2];
        let data = |b: &[u8]| -> Vec<Vec<u8>> {
            mcap::MessageStream::new(b)
                .unwrap()
                .map(|m| m.unwrap().data.to_vec())
                .collect()
        };
        let original = data(&b);
        let mut found = 0;
        for at in start + 9..end {
            let mut c = b.clone();
            c[at] ^= 0x5a;
            match first_damage(&c) {
                Some(d) => {
                    found += 1;
                    assert_eq!(d.offset, start, "flip at {at}: {d}");
                }
                // Undetected: the flip was in a field no reader checks (the chunk's
                // time range): the stream must then read every message unchanged.
                None => assert_eq!(data(&c), original, "flip at {at} not found but the data changed"),
            }
        }
        eprintln!("{} flips in a chunk: {found} located", end - start - 9);
        assert!(found * 10 > (end - start - 9) * 8, "fewer than 80 % located");
    }
}
