//! The serial sinks and the listener over real pseudo-terminal pairs,
//! including unplugging the far end and plugging a new one in.

mod common;

use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use nico_gaze::backoff::Backoff;
use nico_gaze::link::{listen, CellSink, FrameDecoder, LinkError, Message, PtySink, SerialSink};
use serialport::{SerialPort, TTYPort};

/// Pty numbers are reused as soon as one closes, so a test retrying an old
/// path could open another test's new pty: run these tests one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A fresh pty pair: the master stays here as the "motor controller", the
/// slave is closed and only its path is kept, like a device node.
fn pair() -> (TTYPort, String) {
    let (mut master, slave) = TTYPort::pair().expect("pty pair");
    master.set_timeout(Duration::from_millis(50)).unwrap();
    let path = slave.name().expect("slave path");
    (master, path)
}

/// Reads from `port` until `n` items have been decoded or 5 s have passed.
fn read_items(port: &mut TTYPort, n: usize) -> Vec<Result<Message, nico_gaze::link::WireError>> {
    let mut decoder = FrameDecoder::new();
    let mut items = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut buf = [0u8; 256];
    while items.len() < n && Instant::now() < deadline {
        match port.read(&mut buf) {
            Ok(len) => items.extend(decoder.decode(&buf[..len])),
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
            Err(e) => panic!("read: {e}"),
        }
    }
    items
}

fn fast_backoff() -> Backoff {
    Backoff::new(Duration::from_millis(20), Duration::from_millis(80))
}

/// A port opener whose target path the test can change, like a USB adapter
/// coming back under a new device node.
fn movable_opener(path: &Arc<Mutex<String>>) -> impl FnMut() -> serialport::Result<Box<dyn SerialPort>> {
    let path = Arc::clone(path);
    move || {
        let now = path.lock().unwrap().clone();
        serialport::new(now, 115_200)
            .timeout(Duration::from_millis(50))
            .open()
    }
}

#[test]
fn serial_sink_delivers_every_field_over_a_pty() {
    let _one = serial();
    let (mut master, path) = pair();
    let mut sink = SerialSink::new(path, 115_200);
    let sent: Vec<Message> = (0..50)
        .map(|i| {
            if i % 5 == 4 {
                common::status(i)
            } else {
                common::gaze(i)
            }
        })
        .collect();
    for msg in &sent {
        sink.send(msg).unwrap();
    }
    assert!(sink.is_connected());
    let got = read_items(&mut master, sent.len());
    assert_eq!(got, sent.into_iter().map(Ok).collect::<Vec<_>>());
}

#[test]
fn unplug_marks_disconnected_drops_messages_and_reconnects() {
    let _one = serial();
    let (mut master, path) = pair();
    let target = Arc::new(Mutex::new(path));
    let mut sink = SerialSink::with_opener(movable_opener(&target), fast_backoff());

    for seq in 0..3 {
        sink.send(&common::gaze(seq)).unwrap();
    }
    assert_eq!(read_items(&mut master, 3).len(), 3);

    // Unplug: the controller side disappears, and with it the device node.
    drop(master);
    let err = sink.send(&common::gaze(3)).unwrap_err();
    assert!(matches!(err, LinkError::Io(_)), "{err}");
    assert!(!sink.is_connected());
    // While unplugged every send fails fast and nothing is kept.
    for seq in 4..20 {
        assert!(sink.send(&common::gaze(seq)).is_err());
        assert!(!sink.is_connected());
    }
    assert!(matches!(
        sink.send(&common::gaze(20)),
        Err(LinkError::Disconnected { .. })
    ));

    // Plug a new controller in under a new path; after the backoff it is used.
    let (mut master, path) = pair();
    *target.lock().unwrap() = path;
    let deadline = Instant::now() + Duration::from_secs(2);
    let mut seq = 100;
    while sink.send(&common::gaze(seq)).is_err() {
        assert!(Instant::now() < deadline, "never reconnected");
        thread::sleep(Duration::from_millis(5));
    }
    assert!(sink.is_connected());
    for s in seq + 1..seq + 4 {
        sink.send(&common::gaze(s)).unwrap();
    }
    seq += 3;
    let got = read_items(&mut master, 4);
    let want: Vec<_> = (seq - 3..=seq).map(|s| Ok(common::gaze(s))).collect();
    assert_eq!(got, want, "stale or missing messages after reconnect");
}

/// Forwards each write to a channel so the test sees the listener's lines live.
struct Lines(mpsc::Sender<Vec<u8>>);

impl Write for Lines {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let _ = self.0.send(buf.to_vec());
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn listen_prints_a_pty_sink_stream_and_nothing_sent_before_it() {
    let _one = serial();
    let mut sink = PtySink::open().unwrap();
    let path = sink.slave_path().to_str().unwrap().to_owned();
    // Nobody has the slave open yet: reported and dropped, never queued.
    for seq in 1000..1003 {
        let err = sink.send(&common::gaze(seq)).unwrap_err();
        assert!(matches!(err, LinkError::NoPeer), "{err}");
    }

    let stop = Arc::new(AtomicBool::new(false));
    let (tx, rx) = mpsc::channel();
    let listener = {
        let stop = Arc::clone(&stop);
        thread::spawn(move || listen(&path, 115_200, &mut Lines(tx), &stop))
    };

    // Probe until the listener is up, then send the messages that count.
    let mut text = String::new();
    let deadline = Instant::now() + Duration::from_secs(5);
    while text.is_empty() {
        assert!(Instant::now() < deadline, "listener never printed");
        let _ = sink.send(&common::status(1));
        if let Ok(bytes) = rx.recv_timeout(Duration::from_millis(20)) {
            text.push_str(&String::from_utf8(bytes).unwrap());
        }
    }
    let wanted: Vec<Message> = (10..15).map(common::gaze).collect();
    for msg in &wanted {
        sink.send(msg).unwrap();
    }
    let last = wanted.last().unwrap().to_string();
    while !text.contains(&last) {
        assert!(Instant::now() < deadline, "missing lines in {text}");
        if let Ok(bytes) = rx.recv_timeout(Duration::from_millis(50)) {
            text.push_str(&String::from_utf8(bytes).unwrap());
        }
    }
    stop.store(true, Ordering::Relaxed);
    let stats = listener.join().unwrap().unwrap();

    assert!(!text.contains("seq=100"), "stale frames were printed:\n{text}");
    let lines: Vec<&str> = text.lines().filter(|l| l.starts_with("gaze")).collect();
    let want: Vec<String> = wanted.iter().map(Message::to_string).collect();
    assert_eq!(lines, want);
    assert!(text.lines().all(|l| !l.starts_with("error")), "{text}");
    assert_eq!(stats.errors, 0);
}
