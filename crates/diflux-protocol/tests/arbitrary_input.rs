//! Decoders never panic on arbitrary bytes, and every frame they accept re-encodes to itself.

use diflux_protocol::ascii;
use diflux_protocol::fluxgate::{FluxgateProfile, FluxgateReading, FluxgateRequest};
use diflux_protocol::inclinometer::{InclinometerProfile, TiltReading};
use diflux_protocol::mark::{MarkProfile, MarkReading};
use diflux_protocol::modbus::{self, Mbap, Request, Response};
use diflux_protocol::scalar::ScalarProfile;
use proptest::prelude::*;

fn request() -> impl Strategy<Value = Request> {
    prop_oneof![
        (any::<u16>(), 1u16..=125)
            .prop_map(|(address, count)| Request::ReadHolding { address, count }),
        (any::<u16>(), 1u16..=125)
            .prop_map(|(address, count)| Request::ReadInput { address, count }),
        (any::<u16>(), any::<u16>())
            .prop_map(|(address, value)| Request::WriteSingle { address, value }),
        (any::<u16>(), prop::collection::vec(any::<u16>(), 1..=123))
            .prop_map(|(address, values)| Request::WriteMultiple { address, values }),
    ]
}

proptest! {
    #[test]
    fn modbus_decoders_survive_any_bytes(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let _ = Request::decode(&bytes);
        let _ = Request::rtu_frame_len(&bytes);
        let _ = Response::rtu_frame_len(&bytes);
        let _ = modbus::rtu_decode(&bytes);
        let _ = modbus::tcp_decode(&bytes);
        let _ = modbus::tcp_frame_len(&bytes);
        let req = Request::ReadInput { address: 0, count: 2 };
        let _ = Response::decode(&req, &bytes);
        let wm = Request::WriteMultiple { address: 0, values: vec![1, 2] };
        let _ = Response::decode(&wm, &bytes);
    }

    #[test]
    fn ascii_decoders_survive_any_bytes(mut bytes in prop::collection::vec(any::<u8>(), 0..140), crlf in any::<bool>()) {
        if crlf {
            bytes.extend_from_slice(b"\r\n");
        }
        let _ = ascii::unframe(&bytes);
        let _ = ascii::parse_request(&bytes);
        let _ = ascii::Identity::parse(&bytes);
        let _ = TiltReading::parse(&bytes, &InclinometerProfile::default());
        let _ = FluxgateReading::parse(&bytes, 10, &FluxgateProfile::default());
        let _ = FluxgateRequest::parse(&bytes, &FluxgateProfile::default());
        let _ = MarkReading::parse(&bytes, &MarkProfile::default());
    }

    #[test]
    fn the_scalar_stream_survives_any_bytes(
        mut bytes in prop::collection::vec(any::<u8>(), 0..64),
        crlf in any::<bool>(),
    ) {
        if crlf {
            bytes.extend_from_slice(b"\r\n");
        }
        let _ = ScalarProfile::default().stream().unwrap().decode(&bytes);
    }

    #[test]
    fn every_scalar_line_accepted_re_encodes_to_itself(
        line in "[0-9]{8} [0-9]{6}\\.[0-9] [ 0-9]{4}[0-9]\\.[0-9]{2} [0-9]{2}\r\n",
    ) {
        let stream = ScalarProfile::default().stream().unwrap();
        if let Ok(s) = stream.decode(line.as_bytes()) {
            prop_assert_eq!(String::from_utf8(stream.encode(&s).unwrap()).unwrap(), line);
        }
    }

    #[test]
    fn requests_round_trip_through_rtu_and_tcp(req in request(), unit in 1u8..=247, tid in any::<u16>()) {
        let pdu = req.encode();
        let rtu = modbus::rtu_encode(unit, &pdu);
        prop_assert_eq!(Request::rtu_frame_len(&rtu), Some(Ok(rtu.len())));
        let (u, p) = modbus::rtu_decode(&rtu).unwrap();
        prop_assert_eq!(u, unit);
        prop_assert_eq!(&Request::decode(p).unwrap(), &req);
        let tcp = modbus::tcp_encode(Mbap { transaction: tid, unit }, &pdu);
        let (h, p) = modbus::tcp_decode(&tcp).unwrap();
        prop_assert_eq!(h, Mbap { transaction: tid, unit });
        prop_assert_eq!(&Request::decode(p).unwrap(), &req);
    }

    #[test]
    fn one_flipped_bit_is_caught_by_the_crc(req in request(), bit in 0usize..64) {
        let mut rtu = modbus::rtu_encode(1, &req.encode());
        let i = bit % (rtu.len() * 8);
        rtu[i / 8] ^= 1 << (i % 8);
        prop_assert!(modbus::rtu_decode(&rtu).is_err());
    }

    #[test]
    fn one_changed_character_is_caught_by_the_checksum(x in -1800.0f64..1800.0, y in -1800.0f64..1800.0, pos in 1usize..28) {
        let line = TiltReading { x_arcsec: x, y_arcsec: y, temperature_c: 20.0, status: 0 }.encode();
        let p = InclinometerProfile::default();
        prop_assert!(TiltReading::parse(line.as_bytes(), &p).is_ok());
        let mut b = line.into_bytes();
        // A different digit in a numeric field.
        if b[pos].is_ascii_digit() {
            b[pos] = b'0' + (b[pos] - b'0' + 1) % 10;
            prop_assert!(TiltReading::parse(&b, &p).is_err());
        }
    }
}
