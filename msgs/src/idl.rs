//! A parser for the subset of the ROS 2 interface definition language (`.msg`, `.srv`) that
//! `gsg_msgs` uses: primitive types, `string`, unbounded arrays `T[]`, nested types (`pkg/Type`, or
//! `Type` of the same package), constants of primitive types (`uint8 NAME=value`) and `#` comments.
//!
//! The same file is compiled into `build.rs` (which generates the Rust types from `msg/` and
//! `srv/`) and into the library (for tests and for tools that need the field lists, such as
//! rosbag2 schemas and type hashes). It uses `std` only.
//!
//! Anything outside the subset (fixed or bounded arrays, bounded strings, `wstring`, default
//! values, string constants) is rejected with an error naming the line, never silently dropped.

use std::fmt;

/// A primitive ROS 2 type (everything but `string` and nested types).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Primitive {
    Bool,
    Byte,
    Char,
    Int8,
    Uint8,
    Int16,
    Uint16,
    Int32,
    Uint32,
    Int64,
    Uint64,
    Float32,
    Float64,
}

impl Primitive {
    /// Every primitive, in no particular order.
    pub const ALL: [Primitive; 13] = [
        Primitive::Bool,
        Primitive::Byte,
        Primitive::Char,
        Primitive::Int8,
        Primitive::Uint8,
        Primitive::Int16,
        Primitive::Uint16,
        Primitive::Int32,
        Primitive::Uint32,
        Primitive::Int64,
        Primitive::Uint64,
        Primitive::Float32,
        Primitive::Float64,
    ];

    /// The name in `.msg` files.
    pub fn ros_name(self) -> &'static str {
        match self {
            Primitive::Bool => "bool",
            Primitive::Byte => "byte",
            Primitive::Char => "char",
            Primitive::Int8 => "int8",
            Primitive::Uint8 => "uint8",
            Primitive::Int16 => "int16",
            Primitive::Uint16 => "uint16",
            Primitive::Int32 => "int32",
            Primitive::Uint32 => "uint32",
            Primitive::Int64 => "int64",
            Primitive::Uint64 => "uint64",
            Primitive::Float32 => "float32",
            Primitive::Float64 => "float64",
        }
    }

    /// The Rust type that carries it (`byte` and `char` are octets in ROS 2).
    pub fn rust_name(self) -> &'static str {
        match self {
            Primitive::Bool => "bool",
            Primitive::Byte | Primitive::Char | Primitive::Uint8 => "u8",
            Primitive::Int8 => "i8",
            Primitive::Int16 => "i16",
            Primitive::Uint16 => "u16",
            Primitive::Int32 => "i32",
            Primitive::Uint32 => "u32",
            Primitive::Int64 => "i64",
            Primitive::Uint64 => "u64",
            Primitive::Float32 => "f32",
            Primitive::Float64 => "f64",
        }
    }

    /// Parses a `.msg` primitive type name.
    pub fn from_ros_name(name: &str) -> Option<Primitive> {
        Primitive::ALL.into_iter().find(|p| p.ros_name() == name)
    }
}

/// The element type of a field, without the array part.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum BaseType {
    Primitive(Primitive),
    /// Unbounded `string`.
    String,
    /// A nested message type, package resolved (`Cell` in `gsg_msgs` is `gsg_msgs/Cell`).
    Msg {
        package: String,
        name: String,
    },
}

impl fmt::Display for BaseType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BaseType::Primitive(p) => f.write_str(p.ros_name()),
            BaseType::String => f.write_str("string"),
            BaseType::Msg { package, name } => write!(f, "{package}/{name}"),
        }
    }
}

/// A field's type: a base type, or an unbounded sequence of it (`T[]`).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct FieldType {
    pub base: BaseType,
    pub is_array: bool,
}

impl fmt::Display for FieldType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}{}", self.base, if self.is_array { "[]" } else { "" })
    }
}

/// One field of a message, in file order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    pub name: String,
    pub ty: FieldType,
    /// Comment-only lines right above the field (after the type's own doc block), without `#`.
    pub doc: Vec<String>,
    /// The comment on the field's line, if any (without `#`, trimmed).
    pub comment: String,
}

/// A constant (`uint8 STATUS_ACTIVE=0`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Constant {
    pub name: String,
    pub ty: Primitive,
    /// The value as written (validated to parse as the type).
    pub value: String,
    /// Comment-only lines right above the constant, without `#`.
    pub doc: Vec<String>,
    /// The comment on the constant's line, if any.
    pub comment: String,
}

/// A parsed message (or one half of a service).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MsgSpec {
    /// `gsg_msgs`
    pub package: String,
    /// `AgentSensor`, or `GetDeployment_Request` for a service half.
    pub name: String,
    /// The comment-only lines at the top of the text, ended by a blank line.
    pub doc: Vec<String>,
    pub fields: Vec<Field>,
    pub constants: Vec<Constant>,
}

impl MsgSpec {
    /// The nested message types this one uses directly, in order of first use, without repeats.
    pub fn direct_dependencies(&self) -> Vec<(String, String)> {
        let mut out: Vec<(String, String)> = Vec::new();
        for f in &self.fields {
            if let BaseType::Msg { package, name } = &f.ty.base {
                let dep = (package.clone(), name.clone());
                if !out.contains(&dep) {
                    out.push(dep);
                }
            }
        }
        out
    }
}

/// A parsed service.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SrvSpec {
    pub package: String,
    /// `GetDeployment`
    pub name: String,
    /// Named `<name>_Request`.
    pub request: MsgSpec,
    /// Named `<name>_Response`.
    pub response: MsgSpec,
}

/// Why a definition did not parse.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParseError {
    /// 1-based line number in the file.
    pub line: usize,
    pub message: String,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}: {}", self.line, self.message)
    }
}

impl std::error::Error for ParseError {}

fn err<T>(line: usize, message: impl Into<String>) -> Result<T, ParseError> {
    Err(ParseError { line, message: message.into() })
}

fn is_field_name(s: &str) -> bool {
    // ROS 2: lowercase letter first, then lowercase letters, digits, single underscores; no
    // trailing underscore.
    let b = s.as_bytes();
    !b.is_empty()
        && b[0].is_ascii_lowercase()
        && b.iter().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == b'_')
        && !s.contains("__")
        && !s.ends_with('_')
}

fn is_constant_name(s: &str) -> bool {
    let b = s.as_bytes();
    !b.is_empty()
        && b[0].is_ascii_uppercase()
        && b.iter().all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || *c == b'_')
        && !s.contains("__")
        && !s.ends_with('_')
}

fn is_type_name(s: &str) -> bool {
    let b = s.as_bytes();
    !b.is_empty() && b[0].is_ascii_uppercase() && b.iter().all(|c| c.is_ascii_alphanumeric())
}

fn is_package_name(s: &str) -> bool {
    let b = s.as_bytes();
    !b.is_empty()
        && b[0].is_ascii_lowercase()
        && b.iter().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || *c == b'_')
}

fn parse_type(text: &str, package: &str, line: usize) -> Result<FieldType, ParseError> {
    let (base_text, is_array) = match text.find('[') {
        None => (text, false),
        Some(i) => {
            if &text[i..] != "[]" {
                return err(line, format!("`{text}`: only unbounded arrays `T[]` are supported"));
            }
            (&text[..i], true)
        }
    };
    if base_text.contains("<=") {
        return err(line, format!("`{text}`: bounded strings are not supported"));
    }
    let base = if base_text == "string" {
        BaseType::String
    } else if let Some(p) = Primitive::from_ros_name(base_text) {
        BaseType::Primitive(p)
    } else if base_text == "wstring" {
        return err(line, "`wstring` is not supported");
    } else {
        let (pkg, name) = match base_text.split_once('/') {
            Some((pkg, name)) => {
                // `pkg/msg/Type` is accepted too.
                let name = name.strip_prefix("msg/").unwrap_or(name);
                (pkg, name)
            }
            None => (package, base_text),
        };
        if !is_package_name(pkg) || !is_type_name(name) {
            return err(line, format!("`{base_text}` is not a primitive type nor a message type `pkg/Type`"));
        }
        BaseType::Msg { package: pkg.to_string(), name: name.to_string() }
    };
    Ok(FieldType { base, is_array })
}

fn validate_constant(ty: Primitive, value: &str, line: usize) -> Result<(), ParseError> {
    let ok = match ty {
        Primitive::Bool => matches!(value, "true" | "false" | "True" | "False" | "0" | "1"),
        Primitive::Float32 | Primitive::Float64 => value.parse::<f64>().is_ok(),
        Primitive::Int8 => value.parse::<i8>().is_ok(),
        Primitive::Int16 => value.parse::<i16>().is_ok(),
        Primitive::Int32 => value.parse::<i32>().is_ok(),
        Primitive::Int64 => value.parse::<i64>().is_ok(),
        Primitive::Uint8 | Primitive::Byte | Primitive::Char => value.parse::<u8>().is_ok(),
        Primitive::Uint16 => value.parse::<u16>().is_ok(),
        Primitive::Uint32 => value.parse::<u32>().is_ok(),
        Primitive::Uint64 => value.parse::<u64>().is_ok(),
    };
    if ok { Ok(()) } else { err(line, format!("constant value `{value}` is not a valid {}", ty.ros_name())) }
}

/// Parses the text of one `.msg` file (or one half of a `.srv`) of package `package`, naming the
/// type `name`. `first_line` is the 1-based line number of `text`'s first line in its file.
pub fn parse_msg_at(package: &str, name: &str, text: &str, first_line: usize) -> Result<MsgSpec, ParseError> {
    let mut spec = MsgSpec {
        package: package.to_string(),
        name: name.to_string(),
        doc: vec![],
        fields: vec![],
        constants: vec![],
    };
    // Comment-only lines seen since the last item; the first block (before any blank line or item)
    // documents the type itself.
    let mut pending: Vec<String> = Vec::new();
    let mut in_head = true;
    for (i, raw) in text.lines().enumerate() {
        let line = first_line + i;
        let (body, comment) = match raw.find('#') {
            Some(at) => (&raw[..at], raw[at + 1..].trim()),
            None => (raw, ""),
        };
        let body = body.trim();
        if body.is_empty() {
            if raw.trim().is_empty() {
                if in_head && !pending.is_empty() {
                    spec.doc = std::mem::take(&mut pending);
                    in_head = false;
                }
                pending.clear();
            } else {
                pending.push(comment.to_string());
            }
            continue;
        }
        in_head = false;
        let doc = std::mem::take(&mut pending);
        let (ty_text, rest) = match body.split_once(char::is_whitespace) {
            Some((t, r)) => (t, r.trim()),
            None => return err(line, format!("`{body}`: expected `TYPE NAME`")),
        };
        if let Some((cname, value)) = rest.split_once('=') {
            let (cname, value) = (cname.trim(), value.trim());
            if !is_constant_name(cname) {
                return err(line, format!("constant name `{cname}` must be UPPER_CASE"));
            }
            let ty = match Primitive::from_ros_name(ty_text) {
                Some(p) => p,
                None => return err(line, format!("constant `{cname}`: only primitive constants are supported")),
            };
            validate_constant(ty, value, line)?;
            if spec.constants.iter().any(|c| c.name == cname) {
                return err(line, format!("constant `{cname}` defined twice"));
            }
            spec.constants.push(Constant {
                name: cname.to_string(),
                ty,
                value: value.to_string(),
                doc,
                comment: comment.to_string(),
            });
            continue;
        }
        if rest.split_whitespace().count() != 1 {
            return err(line, format!("`{body}`: default values are not supported"));
        }
        if !is_field_name(rest) {
            return err(line, format!("field name `{rest}` must be lower_snake_case"));
        }
        let ty = parse_type(ty_text, package, line)?;
        if spec.fields.iter().any(|f| f.name == rest) {
            return err(line, format!("field `{rest}` defined twice"));
        }
        spec.fields.push(Field { name: rest.to_string(), ty, doc, comment: comment.to_string() });
    }
    Ok(spec)
}

/// Parses the text of one `.msg` file.
pub fn parse_msg(package: &str, name: &str, text: &str) -> Result<MsgSpec, ParseError> {
    parse_msg_at(package, name, text, 1)
}

/// Parses the text of one `.srv` file: request, a line `---`, response.
pub fn parse_srv(package: &str, name: &str, text: &str) -> Result<SrvSpec, ParseError> {
    let lines: Vec<&str> = text.lines().collect();
    let seps: Vec<usize> = lines.iter().enumerate().filter(|(_, l)| l.trim() == "---").map(|(i, _)| i).collect();
    let sep = match seps.as_slice() {
        [one] => *one,
        [] => return err(lines.len().max(1), "a service needs a `---` line between request and response"),
        [_, second, ..] => return err(second + 1, "more than one `---` line"),
    };
    let request = parse_msg_at(package, &format!("{name}_Request"), &lines[..sep].join("\n"), 1)?;
    let response = parse_msg_at(package, &format!("{name}_Response"), &lines[sep + 1..].join("\n"), sep + 2)?;
    Ok(SrvSpec { package: package.to_string(), name: name.to_string(), request, response })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_fields_constants_comments() {
        let text = "# header comment\n\nstd_msgs/Header header # the header\nuint8 A_B=3 # const\n\
                    Cell[] cells\nbool[] flags\nstring name\nfloat64 x#tight\n";
        let s = parse_msg("gsg_msgs", "T", text).unwrap();
        let names: Vec<&str> = s.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["header", "cells", "flags", "name", "x"]);
        assert_eq!(s.fields[0].ty.to_string(), "std_msgs/Header");
        assert_eq!(s.fields[0].comment, "the header");
        assert_eq!(s.fields[1].ty.to_string(), "gsg_msgs/Cell[]");
        assert_eq!(s.fields[2].ty, FieldType { base: BaseType::Primitive(Primitive::Bool), is_array: true });
        assert_eq!(s.fields[3].ty.base, BaseType::String);
        assert_eq!(s.fields[4].comment, "tight");
        assert_eq!(s.doc, ["header comment"]);
        let d = parse_msg("p", "T", "# a\n# b\n\n# c\nuint8 x\n\n# gone\n\n# d\nuint8 K=1\n").unwrap();
        assert_eq!(d.doc, ["a", "b"]);
        assert_eq!(d.fields[0].doc, ["c"]);
        assert_eq!(d.constants[0].doc, ["d"]);
        assert_eq!(s.constants.len(), 1);
        assert_eq!(
            (s.constants[0].name.as_str(), s.constants[0].ty, s.constants[0].value.as_str()),
            ("A_B", Primitive::Uint8, "3")
        );
        assert_eq!(
            s.direct_dependencies(),
            [("std_msgs".to_string(), "Header".to_string()), ("gsg_msgs".to_string(), "Cell".to_string())]
        );
    }

    #[test]
    fn rejects_outside_the_subset() {
        for (text, needle) in [
            ("int32[3] a", "unbounded"),
            ("int32[<=3] a", "unbounded"),
            ("string<=5 a", "bounded strings"),
            ("wstring a", "wstring"),
            ("int32 a 5", "default values"),
            ("string S=\"x\"", "primitive constants"),
            ("uint8 X=300", "not a valid uint8"),
            ("uint8 lower=1", "UPPER_CASE"),
            ("uint8 Bad", "lower_snake_case"),
            ("uint8 a__b", "lower_snake_case"),
            ("foo a", "not a primitive type"),
            ("uint8", "expected"),
            ("uint8 a\nuint8 a", "twice"),
        ] {
            let e = parse_msg("p", "T", text).unwrap_err();
            assert!(e.message.contains(needle), "{text:?}: {e}");
        }
        let e = parse_msg("p", "T", "uint8 a\n\nfoo b").unwrap_err();
        assert_eq!(e.line, 3);
    }

    #[test]
    fn parses_services() {
        let s = parse_srv("p", "S", "uint8 K=1\nuint8 a\n---\n# c\nbool ok\n").unwrap();
        assert_eq!(s.request.name, "S_Request");
        assert_eq!(s.response.name, "S_Response");
        assert_eq!(s.request.fields.len(), 1);
        assert_eq!(s.request.constants.len(), 1);
        assert_eq!(s.response.fields[0].name, "ok");
        assert!(parse_srv("p", "S", "uint8 a\n").is_err());
        assert!(parse_srv("p", "S", "---\n---\n").is_err());
        let e = parse_srv("p", "S", "uint8 a\n---\n\nfoo b\n").unwrap_err();
        assert_eq!(e.line, 4);
    }
}
