//! The SLCAN codec and `SlcanCan`: every frame round-trips, a seeded random campaign of
//! line garbage never panics and is counted, and the firmware's `CanHal` runs over a byte
//! stream that takes one byte at a time.

use std::cell::Cell;
use std::collections::VecDeque;
use std::rc::Rc;

use biped_firmware::can_hal::CanHal;
use biped_firmware::hal::Clock;
use biped_firmware::protocol::{CanFrame, ImuFlags, ImuSample, Joint, JointFeedback, JointFlags};
use biped_firmware::protocol::{Message, TorqueCommand};
use biped_firmware::slcan::{encode_frame, ByteStream, Decoder, Line, SlcanCan};
use biped_firmware::{Config, Mode, Robot};
use biped_model::Params;
use embedded_can::nb::Can;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn random_frame(rng: &mut StdRng) -> CanFrame {
    let len = rng.random_range(0..=8usize);
    let data: Vec<u8> = (0..len).map(|_| rng.random()).collect();
    match rng.random_range(0..3) {
        0 => CanFrame::standard(rng.random_range(0..=0x7FF), &data).unwrap(),
        1 => CanFrame::extended(rng.random_range(0..=0x1FFF_FFFF), &data).unwrap(),
        _ => CanFrame::remote_frame(
            embedded_can::StandardId::new(rng.random_range(0..=0x7FF)).unwrap(),
            len as u8,
        )
        .unwrap(),
    }
}

#[test]
fn every_frame_round_trips() {
    let mut rng = StdRng::seed_from_u64(12);
    let mut d = Decoder::new();
    for _ in 0..100_000 {
        let f = random_frame(&mut rng);
        let line = encode_frame(&f).unwrap();
        let mut out = None;
        for &b in &line {
            if let Some(r) = d.feed(b) {
                assert!(out.is_none(), "two lines from one");
                out = Some(r);
            }
        }
        assert_eq!(
            out,
            Some(Ok(Line::Frame(f))),
            "{:?}",
            std::str::from_utf8(&line)
        );
    }
}

#[test]
fn error_frames_have_no_line() {
    assert_eq!(
        encode_frame(&CanFrame::error_frame(4, [0; 8]).unwrap()),
        None
    );
}

/// Random garbage mixed into a stream of valid lines (seeded, 4 seeds x 200,000 lines):
/// the decoder never panics, every valid line that no garbage touched comes out intact,
/// and every damaged line is counted as exactly one error (or decodes to another valid
/// line, which CAN's own CRC would have caught on a real bus but SLCAN has none).
#[test]
fn garbage_campaign_never_panics_and_is_counted() {
    for seed in 0..4u64 {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut d = Decoder::new();
        let (mut intact, mut damaged, mut errors, mut ok_lines) = (0u64, 0u64, 0u64, 0u64);
        for _ in 0..200_000 {
            let f = random_frame(&mut rng);
            let mut line = encode_frame(&f).unwrap().to_vec();
            let garbled = rng.random_bool(0.3);
            if garbled {
                match rng.random_range(0..4) {
                    // A random byte replaced (not by `\r`: that would split the line).
                    0 => {
                        let i = rng.random_range(0..line.len() - 1);
                        line[i] = loop {
                            let b: u8 = rng.random();
                            if b != b'\r' && b != b'\n' && b != line[i] {
                                break b;
                            }
                        };
                    }
                    // A byte dropped.
                    1 => {
                        let i = rng.random_range(0..line.len() - 1);
                        line.remove(i);
                    }
                    // Random bytes inserted.
                    2 => {
                        for _ in 0..rng.random_range(1..40) {
                            let i = rng.random_range(0..line.len() - 1);
                            let b: u8 = rng.random();
                            if b != b'\r' && b != b'\n' {
                                line.insert(i, b);
                            }
                        }
                    }
                    // A line of pure noise before the frame.
                    _ => {
                        let mut noise: Vec<u8> = (0..rng.random_range(1..60))
                            .map(|_| rng.random::<u8>())
                            .filter(|&b| b != b'\r' && b != b'\n' && b != 0x07)
                            .collect();
                        noise.insert(0, b'X');
                        noise.push(b'\r');
                        noise.extend_from_slice(&line);
                        line = noise;
                    }
                }
            }
            let mut results = Vec::new();
            for &b in &line {
                if let Some(r) = d.feed(b) {
                    results.push(r);
                }
            }
            for r in &results {
                match r {
                    Ok(_) => ok_lines += 1,
                    Err(_) => errors += 1,
                }
            }
            if garbled {
                damaged += 1;
            } else {
                intact += 1;
                assert_eq!(results, [Ok(Line::Frame(f))]);
            }
        }
        // Every damaged line made at least one error, or (rarely) another valid line.
        assert!(errors + (ok_lines - intact) >= damaged, "seed {seed}");
        assert!(
            errors > damaged * 9 / 10,
            "seed {seed}: {errors} errors for {damaged} damaged lines"
        );
        println!("slcan garbage campaign seed {seed}: {damaged} damaged lines, {errors} errors counted, {} damaged lines that still parsed", ok_lines - intact);
    }
}

#[test]
fn pure_noise_never_panics() {
    let mut rng = StdRng::seed_from_u64(99);
    let mut d = Decoder::new();
    let mut lines = 0u64;
    for _ in 0..2_000_000 {
        if d.feed(rng.random()).is_some() {
            lines += 1;
        }
    }
    assert!(lines > 0);
}

/// A byte stream that takes and gives one byte per call at most every other call (a slow
/// UART), with what the other side sent and received.
#[derive(Default)]
struct SlowStream {
    to_mcu: VecDeque<u8>,
    from_mcu: Vec<u8>,
    calls: u64,
}

impl ByteStream for SlowStream {
    type Error = ();

    fn read_byte(&mut self) -> nb::Result<u8, ()> {
        self.to_mcu.pop_front().ok_or(nb::Error::WouldBlock)
    }

    fn write_byte(&mut self, byte: u8) -> nb::Result<(), ()> {
        self.calls += 1;
        if self.calls % 2 == 0 {
            return Err(nb::Error::WouldBlock);
        }
        self.from_mcu.push(byte);
        Ok(())
    }
}

#[test]
fn slcan_can_opens_sends_and_receives() {
    let mut can: SlcanCan<SlowStream> = SlcanCan::new(SlowStream::default());
    can.open();
    assert_eq!(can.stream_mut().from_mcu, b"C\rS8\rO\r");
    can.stream_mut().from_mcu.clear();
    let f = CanFrame::standard(0x10, &[1, 2]).unwrap();
    // The slow stream takes a line over several calls: WouldBlock until it is out.
    assert!(can.transmit(&f).is_ok());
    let mut blocked = 0;
    while can.transmit(&f) == Err(nb::Error::WouldBlock) {
        blocked += 1;
    }
    assert!(blocked > 0);
    while can.transmit(&f) == Err(nb::Error::WouldBlock) {}
    assert!(can
        .stream_mut()
        .from_mcu
        .starts_with(b"t01020102\rt01020102\r"));
    can.stream_mut()
        .to_mcu
        .extend(b"\r\x07t7FF0\rjunk\rt1231\rT000000011AA\r".iter());
    assert_eq!(can.receive(), Ok(CanFrame::standard(0x7FF, &[]).unwrap()));
    assert_eq!(can.receive(), Ok(CanFrame::extended(1, &[0xAA]).unwrap()));
    assert_eq!(can.receive(), Err(nb::Error::WouldBlock));
    let c = *can.counters();
    assert_eq!((c.bells, c.garbage, c.framing_errors), (1, 1, 1));
    assert_eq!(c.errors(), 2);
}

#[test]
fn full_receive_queue_counts_overruns() {
    let mut can: SlcanCan<SlowStream, 2> = SlcanCan::new(SlowStream::default());
    for _ in 0..5 {
        can.stream_mut().to_mcu.extend(b"t0010\r".iter());
    }
    assert_eq!(can.pump(), 5);
    assert_eq!(can.counters().overruns, 3);
    assert_eq!(can.rx_len(), 2);
}

/// Decodes the MCU's transmitted lines into frames.
fn lines_to_frames(bytes: &[u8]) -> Vec<CanFrame> {
    let mut d = Decoder::new();
    bytes
        .iter()
        .filter_map(|&b| d.feed(b))
        .filter_map(|r| match r {
            Ok(Line::Frame(f)) => Some(f),
            _ => None,
        })
        .collect()
}

/// A clock the test sets.
#[derive(Clone, Default)]
struct TestClock(Rc<Cell<u64>>);

impl Clock for TestClock {
    fn now_us(&mut self) -> u64 {
        self.0.get()
    }
}

/// The firmware's `CanHal` unchanged over SLCAN on a slow byte stream, with 1 % of the
/// sensor lines preceded by a line of garbage: it stays in Stand, sends a torque command
/// every tick, and the SLCAN counters hold every garbage line.
#[test]
fn can_hal_over_slcan_stands_through_garbage() {
    let mut robot = Robot::<16>::new(Config::DEFAULT, Params::RABBIT).unwrap();
    robot.request_stand();
    let clock = TestClock::default();
    let mut hal: CanHal<SlcanCan<SlowStream>, TestClock, 8> =
        CanHal::new(SlcanCan::new(SlowStream::default()), clock.clone());
    let mut rng = StdRng::seed_from_u64(5);
    let joints = [
        (Joint::HipLeft, 0.59),
        (Joint::HipRight, 0.34),
        (Joint::KneeLeft, 0.62),
        (Joint::KneeRight, 0.75),
    ];
    let ticks = 2000u64;
    let mut commands = 0;
    let mut garbled = 0;
    for k in 0..ticks {
        let seq = (k % 16) as u8;
        let mut frames = vec![Message::ImuSample(
            ImuSample::new(0.0, 0.0, 9.81, seq, ImuFlags::default()).unwrap(),
        )
        .to_frame()];
        for (joint, angle) in joints {
            let feedback = JointFeedback::new(angle, 0.0, seq, JointFlags::default()).unwrap();
            frames.push(Message::JointFeedback { joint, feedback }.to_frame());
        }
        let stream = hal.link_mut().bus_mut().stream_mut();
        stream.from_mcu.clear();
        for f in frames {
            if rng.random_bool(0.01) {
                garbled += 1;
                stream.to_mcu.extend(b"t1\x00#garbage\r".iter());
            }
            stream.to_mcu.extend(encode_frame(&f).unwrap().iter());
        }
        clock.0.set(k * 1000);
        robot.tick(&mut hal);
        // The slow stream takes a byte every other call: finish the lines.
        for _ in 0..200 {
            hal.link_mut().flush();
            let _ = hal.link_mut().bus_mut().flush_tx();
        }
        let out = lines_to_frames(&hal.link_mut().bus_mut().stream_mut().from_mcu);
        commands += out
            .iter()
            .filter(|f| f.standard_id() == Some(TorqueCommand::ID))
            .count();
    }
    assert_eq!(robot.mode(), Mode::Stand, "{:?}", robot.fault());
    assert_eq!(commands as u64, ticks);
    assert!(garbled > 5);
    let c = *hal.link_mut().bus_mut().counters();
    assert_eq!(c.garbage, garbled, "{c:?}");
    assert_eq!(c.rx_frames, 5 * ticks as u32);
}
