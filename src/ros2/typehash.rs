//! RIHS01 type hashes (REP 2011), computed from the message definitions
//! codewheel writes into its MCAP schemas ([`crate::ros2::msg`]), not typed
//! in: the `ros2msg` text (the top type's fields, then each referenced type
//! after a `MSG: pkg/Name` line) is parsed into ROS 2's type description
//! (`type_description_interfaces/msg/TypeDescription`), that is written as
//! the JSON `rosidl_generator_type_description` hashes (keys in the
//! message's order, `", "` and `": "` separators, no default values, the
//! referenced types sorted by name), and the hash is its SHA-256:
//! `RIHS01_` and 64 lowercase hex digits.
//!
//! The field type ids are `type_description_interfaces/msg/FieldType`'s: a
//! base id (nested 1, int8 2 ... string 17, bounded string 21), plus 48 for
//! a fixed array `T[N]`, 96 for a bounded sequence `T[<=N]`, 144 for a
//! sequence `T[]`.

use crate::error::{Error, Result};
use sha2::{Digest, Sha256};
use std::fmt::Write;

/// One field of a type description.
#[derive(Clone, Debug, PartialEq, Eq)]
struct Field {
    name: String,
    type_id: u8,
    capacity: u64,
    string_capacity: u64,
    nested_type_name: String,
}

/// One type: its name (`pkg/msg/Name`) and fields, in order.
#[derive(Clone, Debug, PartialEq, Eq)]
struct TypeDescription {
    type_name: String,
    fields: Vec<Field>,
}

const NESTED_TYPE: u8 = 1;
const ARRAY: u8 = 48;
const BOUNDED_SEQUENCE: u8 = 96;
const SEQUENCE: u8 = 144;

/// The base id of a primitive `.msg` type (`char` is `uint8` in ROS 2's
/// IDL, `byte` an octet).
fn primitive_id(name: &str) -> Option<u8> {
    Some(match name {
        "int8" => 2,
        "uint8" | "char" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        "string" => 17,
        "wstring" => 18,
        _ => return None,
    })
}

/// `pkg/Name` or `pkg/msg/Name` as `pkg/msg/Name`; a bare `Name` is of `package`.
fn full_name(name: &str, package: &str) -> String {
    match name.split('/').collect::<Vec<_>>()[..] {
        [pkg, n] => format!("{pkg}/msg/{n}"),
        [_, _, _] => name.to_string(),
        _ => format!("{package}/msg/{name}"),
    }
}

fn bad(what: &str, line: &str, reason: &str) -> Error {
    Error::InvalidParameter(format!("message definition {what}: {line:?}: {reason}"))
}

/// One `type name` line of a `.msg` definition (comments, blank lines and
/// constants are no fields: `None`).
fn parse_field(line: &str, package: &str, what: &str) -> Result<Option<Field>> {
    let line = line.split('#').next().unwrap_or("").trim();
    if line.is_empty() {
        return Ok(None);
    }
    let mut parts = line.split_whitespace();
    let (Some(ty), Some(name)) = (parts.next(), parts.next()) else { return Err(bad(what, line, "not `type name`")) };
    if name.contains('=') || parts.clone().next().is_some_and(|p| p.starts_with('=')) {
        return Ok(None); // a constant
    }
    let number = |s: &str| s.parse::<u64>().map_err(|_| bad(what, line, "a bound that is no number"));
    let (base, offset, capacity) = match ty.split_once('[') {
        None => (ty, 0, 0),
        Some((base, rest)) => {
            let inner = rest.strip_suffix(']').ok_or_else(|| bad(what, line, "an array without its `]`"))?;
            match inner {
                "" => (base, SEQUENCE, 0),
                b if b.starts_with("<=") => (base, BOUNDED_SEQUENCE, number(&b[2..])?),
                n => (base, ARRAY, number(n)?),
            }
        }
    };
    let (base, string_capacity) = match base.split_once("<=") {
        Some((s @ ("string" | "wstring"), n)) => (s, number(n)?),
        Some(_) => return Err(bad(what, line, "a bound on a type other than a string")),
        None => (base, 0),
    };
    let (id, nested) = match primitive_id(base) {
        // Bounded strings: 21 and 22.
        Some(id) if string_capacity > 0 => (id + 4, String::new()),
        Some(id) => (id, String::new()),
        None => (NESTED_TYPE, full_name(base, package)),
    };
    Ok(Some(Field { name: name.to_string(), type_id: id + offset, capacity, string_capacity, nested_type_name: nested }))
}

/// The types of a `ros2msg` schema text whose first section is `top`.
fn parse_schema(top: &str, schema: &str) -> Result<Vec<TypeDescription>> {
    let package = |name: &str| name.split('/').next().unwrap_or("").to_string();
    let mut types = vec![TypeDescription { type_name: full_name(top, ""), fields: Vec::new() }];
    let mut pkg = package(top);
    for line in schema.lines() {
        if line.starts_with("====") {
            continue;
        }
        if let Some(name) = line.strip_prefix("MSG: ") {
            pkg = package(name.trim());
            types.push(TypeDescription { type_name: full_name(name.trim(), ""), fields: Vec::new() });
            continue;
        }
        let what = types.last().map(|t| t.type_name.clone()).unwrap_or_default();
        if let Some(field) = parse_field(line, &pkg, &what)? {
            types.last_mut().expect("the top type is first").fields.push(field);
        }
    }
    Ok(types)
}

fn write_description(out: &mut String, t: &TypeDescription) {
    let _ = write!(out, "{{\"type_name\": \"{}\", \"fields\": [", t.type_name);
    for (i, f) in t.fields.iter().enumerate() {
        let sep = if i == 0 { "" } else { ", " };
        let _ = write!(
            out,
            "{sep}{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \"nested_type_name\": \"{}\"}}}}",
            f.name, f.type_id, f.capacity, f.string_capacity, f.nested_type_name
        );
    }
    out.push_str("]}");
}

/// The JSON of `top`'s type description and the types it refers to, as
/// the hash takes it.
fn hashed_json(top: &str, schema: &str) -> Result<String> {
    let types = parse_schema(top, schema)?;
    let find = |name: &str| types.iter().find(|t| t.type_name == name);
    // Every type the top one refers to, through any depth, once.
    let mut referenced: Vec<&TypeDescription> = Vec::new();
    let mut stack = vec![&types[0]];
    while let Some(t) = stack.pop() {
        for f in t.fields.iter().filter(|f| !f.nested_type_name.is_empty()) {
            let n = &f.nested_type_name;
            if referenced.iter().any(|r| &r.type_name == n) {
                continue;
            }
            let r = find(n).ok_or_else(|| {
                Error::InvalidParameter(format!("message definition of {top}: {n} is used but not defined (no `MSG: {n}` section)"))
            })?;
            referenced.push(r);
            stack.push(r);
        }
    }
    referenced.sort_by(|a, b| a.type_name.cmp(&b.type_name));
    let mut out = String::from("{\"type_description\": ");
    write_description(&mut out, &types[0]);
    out.push_str(", \"referenced_type_descriptions\": [");
    for (i, r) in referenced.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        write_description(&mut out, r);
    }
    out.push_str("]}");
    Ok(out)
}

/// The RIHS01 hash of the type `top` (`pkg/msg/Name`) whose `ros2msg`
/// definition, with every type it uses, is `schema`.
///
/// # Errors
/// When the definition cannot be parsed, or a type it uses is not in it.
pub fn rihs01(top: &str, schema: &str) -> Result<String> {
    let digest = Sha256::digest(hashed_json(top, schema)?.as_bytes());
    let mut hex = String::from("RIHS01_");
    for b in digest {
        let _ = write!(hex, "{b:02x}");
    }
    Ok(hex)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_string_hashes_to_the_value_rmw_zenohs_design_document_gives() {
        // ros2/rmw_zenoh docs/design.md, "Topic and Service name mapping to Zenoh key expressions".
        assert_eq!(
            rihs01("std_msgs/msg/String", "string data\n").unwrap(),
            "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
        );
        let json = hashed_json("std_msgs/msg/String", "# a comment\nstring data  # the text\nint32 ANSWER=42\n").unwrap();
        assert_eq!(
            json,
            "{\"type_description\": {\"type_name\": \"std_msgs/msg/String\", \"fields\": [{\"name\": \"data\", \"type\": \
             {\"type_id\": 17, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"\"}}]}, \
             \"referenced_type_descriptions\": []}"
        );
    }

    #[test]
    fn field_types_take_fieldtypes_ids() {
        let f = |l: &str| parse_field(l, "p", "t").unwrap().unwrap();
        assert_eq!((f("float64[] v").type_id, f("float64[] v").capacity), (11 + 144, 0));
        assert_eq!((f("float64[9] k").type_id, f("float64[9] k").capacity), (11 + 48, 9));
        assert_eq!((f("uint8[<=4] b").type_id, f("uint8[<=4] b").capacity), (3 + 96, 4));
        assert_eq!((f("string<=8 s").type_id, f("string<=8 s").string_capacity), (21, 8));
        assert_eq!(f("Other o").nested_type_name, "p/msg/Other");
        assert_eq!(f("geometry_msgs/Point p").nested_type_name, "geometry_msgs/msg/Point");
        assert!(parse_field("int32 X = 3", "p", "t").unwrap().is_none());
        assert!(parse_field("float64[x] v", "p", "t").is_err());
        assert!(rihs01("a/msg/B", "c/D d\n").unwrap_err().to_string().contains("c/msg/D"));
    }
}
