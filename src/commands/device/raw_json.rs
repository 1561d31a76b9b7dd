//! `device raw --json`: one raw exchange as one JSON object, with the field names
//! `docs/devices.md` documents.

use diflux_devices::RawExchange;
use diflux_devices::raw::{Decoded, MapQuantity, Reading, escaped, hex, table_name};
use serde_json::{Map, Value as Json, json};

/// The exchange as one JSON object: where, what was asked, the bytes both ways in hex (and
/// as escaped text for a line device), then the decoded parts by kind, and the error.
pub fn exchange(x: &RawExchange) -> Json {
    let mut registers = Vec::new();
    let mut quantities = Vec::new();
    let mut steps = Vec::new();
    let mut fields = Vec::new();
    let mut numbers = Vec::new();
    let mut notes = Map::new();
    for d in &x.decoded {
        match d {
            Decoded::Register {
                table,
                address,
                value,
            } => registers.push(json!({
                "table": table_name(*table),
                "address": address,
                "value": value,
            })),
            Decoded::Quantity(q) => quantities.push(quantity(q)),
            Decoded::Step(s) => steps.push(json!({
                "register": s.register,
                "value": s.value,
                "sequences": s.sequences,
            })),
            Decoded::Field { name, text, value } => fields.push(json!({
                "name": name,
                "text": text,
                "value": value,
            })),
            Decoded::Number {
                label,
                value,
                unit,
                converted,
            } => numbers.push(json!({
                "name": label,
                "value": value,
                "unit": unit,
                "converted": converted.map(|(v, u)| json!({"value": v, "unit": u})),
            })),
            Decoded::Note { label, text } => {
                notes.insert(label.clone(), json!(text));
            }
        }
    }
    let text = |bytes: &[u8]| x.text.then(|| escaped(bytes));
    json!({
        "device": x.device,
        "port": x.location.port,
        "address": (x.location.address != "-").then_some(&x.location.address),
        "asked": x.asked,
        "request_hex": hex(&x.sent),
        "reply_hex": hex(&x.received),
        "request_text": text(&x.sent),
        "reply_text": text(&x.received),
        "registers": registers,
        "quantities": quantities,
        "steps": steps,
        "fields": fields,
        "values": numbers,
        "notes": notes,
        "ok": x.ok(),
        "error": x.error,
    })
}

/// One quantity of the register map: where it is, its value and unit, and by its kind the
/// degrees of a position or the flags of a status word; `value` null and `error` set when
/// the registers do not give it.
fn quantity(q: &MapQuantity) -> Json {
    let mut o = json!({
        "name": q.name,
        "table": table_name(q.table),
        "address": q.address,
        "registers": q.registers,
        "place": q.place(),
        "value": Json::Null,
        "unit": "",
        "error": Json::Null,
    });
    let more = match &q.reading {
        Reading::Counts {
            counts,
            degrees,
            counts_per_rev,
        } => json!({
            // Whole counts are written as integers (a float register may hold a fraction).
            "value": if counts.fract() == 0.0 && counts.abs() < 2f64.powi(53) {
                json!(*counts as i64)
            } else {
                json!(counts)
            },
            "unit": "counts",
            "degrees": degrees,
            "in_circle": (0.0..f64::from(*counts_per_rev)).contains(counts),
        }),
        Reading::Physical { value, unit } => json!({ "value": value, "unit": unit }),
        Reading::Flags { word, flags } => {
            let flags: Map<String, Json> = flags
                .iter()
                .map(|(n, on)| ((*n).to_string(), json!(on)))
                .collect();
            json!({ "value": word, "flags": flags })
        }
        Reading::Code(c) => json!({ "value": c }),
        Reading::Firmware { major, minor } => json!({ "value": format!("{major}.{minor:02}") }),
        Reading::Count(n) => json!({ "value": n }),
        Reading::Invalid(e) => json!({ "error": e }),
        Reading::Partial => {
            json!({ "error": format!("only partly covered: ask for {}", q.place()) })
        }
    };
    if let (Some(o), Json::Object(more)) = (o.as_object_mut(), more) {
        o.extend(more);
    }
    o
}
