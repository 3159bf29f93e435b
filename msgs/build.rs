//! Generates the Rust types of `gsg_msgs` from `msg/*.msg` and `srv/*.srv` (the one source of the
//! wire types) into `$OUT_DIR/gsg_msgs_generated.rs`, which `src/lib.rs` includes.
//!
//! Per message `X`: `pub struct X` (fields in file order, serde derives, so the CDR layout is the
//! file order), its constants as associated consts, and `impl RosMessage` (package, names, the raw
//! definition text, the dependency closure) plus `impl ros2_client::Message`. Per service `S`:
//! `S_Request`, `S_Response` (each a `RosMessage` of kind `srv`) and a marker `S: RosService`.

#[allow(dead_code)]
#[path = "src/idl.rs"]
mod idl;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use idl::{BaseType, FieldType, MsgSpec, Primitive, SrvSpec};

const PACKAGE: &str = "gsg_msgs";

/// One interface type the generated code can refer to.
struct Known {
    /// Rust path, from the crate root.
    rust_path: String,
    /// Direct dependencies as ROS names `pkg/msg/Type`.
    deps: Vec<String>,
}

fn ros_name(package: &str, kind: &str, name: &str) -> String {
    format!("{package}/{kind}/{name}")
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

/// `*.ext` files in `dir`, sorted by name.
fn files(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("reading {}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    out.sort();
    out
}

fn stem(path: &Path) -> String {
    path.file_stem().and_then(|s| s.to_str()).expect("file name").to_string()
}

const RUST_KEYWORDS: &[&str] = &[
    "as", "async", "await", "break", "const", "continue", "dyn", "else", "enum", "extern", "false", "fn", "for", "if",
    "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return", "static", "struct", "trait",
    "true", "type", "unsafe", "use", "where", "while", "abstract", "become", "box", "do", "final", "gen", "macro",
    "override", "priv", "try", "typeof", "unsized", "virtual", "yield",
];

fn rust_ident(name: &str) -> String {
    if matches!(name, "self" | "super" | "crate") {
        panic!("field name `{name}` cannot be a Rust identifier");
    }
    if RUST_KEYWORDS.contains(&name) { format!("r#{name}") } else { name.to_string() }
}

/// Escapes `.msg` comment text for rustdoc: outside code spans, `<`/`>` are not HTML tags
/// (`drone_<i>`) and `[`/`]` are not links (`cells[i]`).
fn doc_text(line: &str) -> String {
    line.split('`')
        .enumerate()
        .map(|(i, part)| {
            if i % 2 == 1 {
                part.to_string()
            } else {
                part.replace('<', "&lt;").replace('>', "&gt;").replace('[', "\\[").replace(']', "\\]")
            }
        })
        .collect::<Vec<_>>()
        .join("`")
}

fn doc_attr(out: &mut String, indent: &str, lines: &[String]) {
    for l in lines {
        let l = doc_text(l);
        let text = if l.is_empty() { String::new() } else { format!(" {l}") };
        writeln!(out, "{indent}#[doc = {text:?}]").unwrap();
    }
}

fn rust_type(ty: &FieldType, known: &BTreeMap<String, Known>, owner: &str) -> String {
    let base = match &ty.base {
        BaseType::Primitive(p) => p.rust_name().to_string(),
        BaseType::String => "::std::string::String".to_string(),
        BaseType::Msg { package, name } => {
            let key = ros_name(package, "msg", name);
            match known.get(&key) {
                Some(k) => k.rust_path.clone(),
                None => panic!(
                    "{owner}: unknown type `{package}/{name}` (known: {})",
                    known.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            }
        }
    };
    if ty.is_array { format!("::std::vec::Vec<{base}>") } else { base }
}

fn const_value(ty: Primitive, value: &str) -> String {
    match ty {
        Primitive::Bool => matches!(value, "true" | "True" | "1").to_string(),
        Primitive::Float32 | Primitive::Float64 if !value.contains(['.', 'e', 'E']) => format!("{value}.0"),
        _ => value.to_string(),
    }
}

/// The transitive dependencies of `direct`, depth first, each once, in order of first use.
fn closure(direct: &[String], known: &BTreeMap<String, Known>) -> Vec<String> {
    fn visit(name: &str, known: &BTreeMap<String, Known>, out: &mut Vec<String>) {
        if out.iter().any(|n| n == name) {
            return;
        }
        out.push(name.to_string());
        for d in &known[name].deps {
            visit(d, known, out);
        }
    }
    let mut out = Vec::new();
    for d in direct {
        visit(d, known, &mut out);
    }
    out
}

fn direct_deps(spec: &MsgSpec) -> Vec<String> {
    spec.direct_dependencies().iter().map(|(p, n)| ros_name(p, "msg", n)).collect()
}

/// Emits one struct with its consts and trait impls. `kind` is `msg` or `srv`; `definition` is a
/// Rust expression for the raw text.
fn emit_struct(
    out: &mut String,
    spec: &MsgSpec,
    kind: &str,
    definition: &str,
    known: &BTreeMap<String, Known>,
    extra_doc: &[String],
) {
    let name = &spec.name;
    let owner = format!("{}/{kind}/{name}", spec.package);
    let mut doc = spec.doc.clone();
    if !doc.is_empty() && !extra_doc.is_empty() {
        doc.push(String::new());
    }
    doc.extend(extra_doc.iter().cloned());
    doc_attr(out, "", &doc);
    writeln!(out, "#[derive(Debug, Clone, PartialEq, Default, ::serde::Serialize, ::serde::Deserialize)]").unwrap();
    if name.contains('_') {
        writeln!(out, "#[allow(non_camel_case_types)]").unwrap();
    }
    writeln!(out, "pub struct {name} {{").unwrap();
    for f in &spec.fields {
        let mut lines = f.doc.clone();
        if !f.comment.is_empty() {
            lines.push(f.comment.clone());
        }
        lines.push(format!("`{}`", f.ty));
        doc_attr(out, "    ", &lines);
        writeln!(out, "    pub {}: {},", rust_ident(&f.name), rust_type(&f.ty, known, &owner)).unwrap();
    }
    writeln!(out, "}}\n").unwrap();
    if !spec.constants.is_empty() {
        writeln!(out, "impl {name} {{").unwrap();
        for c in &spec.constants {
            let mut lines = c.doc.clone();
            if !c.comment.is_empty() {
                lines.push(c.comment.clone());
            }
            lines.push(format!("`{} {}={}`", c.ty.ros_name(), c.name, c.value));
            doc_attr(out, "    ", &lines);
            writeln!(out, "    pub const {}: {} = {};", c.name, c.ty.rust_name(), const_value(c.ty, &c.value)).unwrap();
        }
        writeln!(out, "}}\n").unwrap();
    }
    let deps = closure(&direct_deps(spec), known);
    writeln!(out, "impl crate::RosMessage for {name} {{").unwrap();
    writeln!(out, "    const PACKAGE: &'static str = {:?};", spec.package).unwrap();
    writeln!(out, "    const KIND: &'static str = {kind:?};").unwrap();
    writeln!(out, "    const NAME: &'static str = {name:?};").unwrap();
    writeln!(out, "    const ROS_TYPE_NAME: &'static str = {:?};", ros_name(&spec.package, kind, name)).unwrap();
    writeln!(out, "    const DDS_TYPE_NAME: &'static str = {:?};", format!("{}::{kind}::dds_::{name}_", spec.package))
        .unwrap();
    writeln!(out, "    const DEFINITION: &'static str = {definition};").unwrap();
    writeln!(out, "    const DEPENDENCIES: &'static [&'static str] = &{deps:?};").unwrap();
    writeln!(out, "}}\n").unwrap();
    writeln!(out, "impl ::ros2_client::Message for {name} {{}}\n").unwrap();
}

fn main() {
    let dir = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"));
    for p in ["msg", "srv", "ros_deps", "src/idl.rs"] {
        println!("cargo:rerun-if-changed={p}");
    }

    // The hand-written standard types (src/lib.rs), known by their definitions in ros_deps/.
    let mut known: BTreeMap<String, Known> = BTreeMap::new();
    for (pkg, name, path) in [
        ("builtin_interfaces", "Time", "crate::builtin_interfaces::Time"),
        ("std_msgs", "Header", "crate::std_msgs::Header"),
    ] {
        let file = dir.join(format!("ros_deps/{pkg}/msg/{name}.msg"));
        let spec = idl::parse_msg(pkg, name, &read(&file)).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        known.insert(ros_name(pkg, "msg", name), Known { rust_path: path.to_string(), deps: direct_deps(&spec) });
    }

    let mut msgs: Vec<(MsgSpec, String)> = Vec::new();
    for file in files(&dir.join("msg"), "msg") {
        let name = stem(&file);
        let spec = idl::parse_msg(PACKAGE, &name, &read(&file)).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        known.insert(
            ros_name(PACKAGE, "msg", &name),
            Known { rust_path: format!("crate::msg::{name}"), deps: direct_deps(&spec) },
        );
        msgs.push((spec, format!("msg/{name}.msg")));
    }
    let mut srvs: Vec<(SrvSpec, String)> = Vec::new();
    for file in files(&dir.join("srv"), "srv") {
        let name = stem(&file);
        let spec = idl::parse_srv(PACKAGE, &name, &read(&file)).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        srvs.push((spec, format!("srv/{name}.srv")));
    }
    // Every referenced type must be known (rust_type panics otherwise) and the graph acyclic.
    for k in known.keys() {
        let mut seen = vec![k.clone()];
        let mut stack = known[k].deps.clone();
        while let Some(d) = stack.pop() {
            if !known.contains_key(&d) {
                panic!("{k}: unknown type `{d}`");
            }
            if d == *k {
                panic!("{k} contains itself");
            }
            if !seen.contains(&d) {
                seen.push(d.clone());
                stack.extend(known[&d].deps.iter().cloned());
            }
        }
    }

    let mut out = String::new();
    writeln!(out, "// @generated by msgs/build.rs from msg/*.msg and srv/*.srv. Do not edit.\n").unwrap();
    let include = |rel: &str| format!("include_str!(concat!(env!(\"CARGO_MANIFEST_DIR\"), \"/{rel}\"))");

    writeln!(out, "/// The messages of `gsg_msgs` (`msg/*.msg`).").unwrap();
    writeln!(out, "pub mod msg {{").unwrap();
    let mut body = String::new();
    for (spec, rel) in &msgs {
        emit_struct(
            &mut body,
            spec,
            "msg",
            &include(rel),
            &known,
            &[format!("ROS 2 type `{PACKAGE}/msg/{}`.", spec.name)],
        );
    }
    writeln!(body, "/// The ROS names (`gsg_msgs/msg/X`) of every message type of the package.").unwrap();
    let all: Vec<String> = msgs.iter().map(|(s, _)| ros_name(PACKAGE, "msg", &s.name)).collect();
    writeln!(body, "pub const ALL: &[&str] = &{all:?};").unwrap();
    for line in body.lines() {
        if line.is_empty() { writeln!(out) } else { writeln!(out, "    {line}") }.unwrap();
    }
    writeln!(out, "}}\n").unwrap();

    writeln!(out, "/// The services of `gsg_msgs` (`srv/*.srv`).").unwrap();
    writeln!(out, "pub mod srv {{").unwrap();
    let mut body = String::new();
    for (spec, rel) in &srvs {
        let name = &spec.name;
        // A service half's definition is its part of the .srv text.
        let (req_def, resp_def) =
            (format!("crate::split_srv({}).0", include(rel)), format!("crate::split_srv({}).1", include(rel)));
        emit_struct(
            &mut body,
            &spec.request,
            "srv",
            &req_def,
            &known,
            &[format!("Request of `{PACKAGE}/srv/{name}`.")],
        );
        emit_struct(
            &mut body,
            &spec.response,
            "srv",
            &resp_def,
            &known,
            &[format!("Response of `{PACKAGE}/srv/{name}`.")],
        );
        let mut doc = spec.request.doc.clone();
        if !doc.is_empty() {
            doc.push(String::new());
        }
        doc.push(format!("ROS 2 service type `{PACKAGE}/srv/{name}`: [`{name}_Request`] -> [`{name}_Response`]."));
        doc_attr(&mut body, "", &doc);
        writeln!(body, "#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]").unwrap();
        writeln!(body, "pub struct {name};\n").unwrap();
        writeln!(body, "impl crate::RosService for {name} {{").unwrap();
        writeln!(body, "    type Request = {name}_Request;").unwrap();
        writeln!(body, "    type Response = {name}_Response;").unwrap();
        writeln!(body, "    const PACKAGE: &'static str = {PACKAGE:?};").unwrap();
        writeln!(body, "    const NAME: &'static str = {name:?};").unwrap();
        writeln!(body, "    const ROS_TYPE_NAME: &'static str = {:?};", ros_name(PACKAGE, "srv", name)).unwrap();
        writeln!(body, "    const DEFINITION: &'static str = {};", include(rel)).unwrap();
        writeln!(body, "}}\n").unwrap();
    }
    writeln!(body, "/// The ROS names (`gsg_msgs/srv/X`) of every service type of the package.").unwrap();
    let all: Vec<String> = srvs.iter().map(|(s, _)| ros_name(PACKAGE, "srv", &s.name)).collect();
    writeln!(body, "pub const ALL: &[&str] = &{all:?};").unwrap();
    for line in body.lines() {
        if line.is_empty() { writeln!(out) } else { writeln!(out, "    {line}") }.unwrap();
    }
    writeln!(out, "}}\n").unwrap();

    // The definition text of every known message type, for schemas.
    writeln!(out, "/// `(ROS name, definition text)` of every message type known to this crate, the standard").unwrap();
    writeln!(out, "/// dependencies included.").unwrap();
    writeln!(out, "pub const DEFINITIONS: &[(&str, &str)] = &[").unwrap();
    // Every standard definition in ros_deps/<pkg>/msg/ (the ones gsg_msgs uses, and the standard
    // types the runtime publishes: map, markers, clock).
    let mut pkgs: Vec<PathBuf> = std::fs::read_dir(dir.join("ros_deps"))
        .unwrap_or_else(|e| panic!("reading ros_deps: {e}"))
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.is_dir())
        .collect();
    pkgs.sort();
    for pkg_dir in pkgs {
        let pkg = pkg_dir.file_name().and_then(|s| s.to_str()).expect("package name").to_string();
        for file in files(&pkg_dir.join("msg"), "msg") {
            let name = stem(&file);
            idl::parse_msg(&pkg, &name, &read(&file)).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            writeln!(
                out,
                "    ({:?}, {}),",
                ros_name(&pkg, "msg", &name),
                include(&format!("ros_deps/{pkg}/msg/{name}.msg"))
            )
            .unwrap();
        }
    }
    for (spec, rel) in &msgs {
        writeln!(out, "    ({:?}, {}),", ros_name(PACKAGE, "msg", &spec.name), include(rel)).unwrap();
    }
    writeln!(out, "];").unwrap();

    let dest = PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR")).join("gsg_msgs_generated.rs");
    std::fs::write(&dest, out).unwrap_or_else(|e| panic!("writing {}: {e}", dest.display()));
}
