//! The PuzzleBot firmware's protocol, byte for byte: the base sends the ASCII text "L,R" (left
//! and right PWM, integers, |PWM| ≤ 250, no terminator) and the robot answers the 9 bytes
//! "%04d,%04d", the PWM it applied; "0,0" brakes. Pure functions: the TCP side is
//! [`crate::link`].

use crate::link::{BadAnswer, Firmware, WheelPwm};

/// The largest |PWM| the firmware takes.
pub const MAX_PWM: i32 = 250;

/// The PuzzleBot firmware (ESP8266 in front of an ATmega328P and two DRV8833).
#[derive(Debug, Clone, Copy, Default)]
pub struct PuzzleBot;

impl Firmware for PuzzleBot {
    fn request(&self, pwm: WheelPwm) -> Vec<u8> {
        format!("{},{}", pwm.left, pwm.right).into_bytes()
    }

    fn answer_len(&self) -> usize {
        9
    }

    fn parse_answer(&self, bytes: &[u8]) -> Result<WheelPwm, BadAnswer> {
        parse_answer(bytes)
    }

    fn max_pwm(&self) -> i32 {
        MAX_PWM
    }
}

/// The robot's answer "%04d,%04d": two fields of four characters (a sign or a digit, then
/// digits) around a comma, each within ±250.
pub fn parse_answer(bytes: &[u8]) -> Result<WheelPwm, BadAnswer> {
    if bytes.len() != 9 || bytes[4] != b',' {
        return Err(BadAnswer::Malformed(bytes.to_vec()));
    }
    let field = |f: &[u8]| -> Option<i32> {
        let digits_ok =
            f[1..].iter().all(u8::is_ascii_digit) && (f[0].is_ascii_digit() || f[0] == b'-');
        let v: i32 = std::str::from_utf8(f).ok()?.parse().ok()?;
        (digits_ok && v.abs() <= MAX_PWM).then_some(v)
    };
    match (field(&bytes[..4]), field(&bytes[5..])) {
        (Some(left), Some(right)) => Ok(WheelPwm { left, right }),
        _ => Err(BadAnswer::Malformed(bytes.to_vec())),
    }
}

/// What the emulated firmware makes of a request: "L,R" with two integers (clamped to ±250,
/// as the motor driver would saturate), or None for anything else.
pub fn parse_request(bytes: &[u8]) -> Option<WheelPwm> {
    let text = std::str::from_utf8(bytes).ok()?;
    let (l, r) = text.split_once(',')?;
    let clamp = |v: i32| v.clamp(-MAX_PWM, MAX_PWM);
    Some(WheelPwm {
        left: clamp(l.parse().ok()?),
        right: clamp(r.parse().ok()?),
    })
}

/// The firmware's answer to a request it applied.
pub fn answer(pwm: WheelPwm) -> Vec<u8> {
    format!("{:04},{:04}", pwm.left, pwm.right).into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pwm(left: i32, right: i32) -> WheelPwm {
        WheelPwm { left, right }
    }

    #[test]
    fn requests_are_bare_integers_without_terminator() {
        assert_eq!(PuzzleBot.request(pwm(120, -35)), b"120,-35");
        assert_eq!(PuzzleBot.request(pwm(0, 0)), b"0,0");
        assert_eq!(PuzzleBot.request(pwm(-250, 250)), b"-250,250");
    }

    #[test]
    fn answers_are_nine_bytes_zero_padded() {
        assert_eq!(answer(pwm(120, -35)), b"0120,-035");
        assert_eq!(answer(pwm(0, 0)), b"0000,0000");
        assert_eq!(answer(pwm(-250, 5)), b"-250,0005");
        for a in [pwm(120, -35), pwm(0, 0), pwm(-250, 250), pwm(-1, 1)] {
            assert_eq!(answer(a).len(), 9);
            assert_eq!(parse_answer(&answer(a)), Ok(a));
        }
    }

    #[test]
    fn garbage_answers_are_refused() {
        for bad in [
            &b"0120,-03"[..],
            b"0120;-035",
            b"0120,-03x",
            b"+120,0035",
            b"0251,0000",
            b"0000,-251",
            b"\xff\xff\xff\xff,0000",
            b"",
            b"0120,-0350",
        ] {
            assert!(parse_answer(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn the_emulated_firmware_reads_requests() {
        assert_eq!(parse_request(b"120,-35"), Some(pwm(120, -35)));
        assert_eq!(parse_request(b"999,-999"), Some(pwm(250, -250)));
        assert_eq!(parse_request(b"120,-3550,0"), None);
        assert_eq!(parse_request(b"abc"), None);
    }
}
