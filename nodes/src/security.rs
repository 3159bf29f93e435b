//! DDS Security for the graph (OMG DDS Security 1.1, SROS2's keystore layout): who may write and
//! read which topic ([`access`], pure), the governance and permissions documents ([`governance_xml`],
//! [`permissions_xml`], pure), the keystore `gsg security keystore` writes (two CAs, one enclave
//! per node: [`create_keystore`]), and how a node finds its enclave from ROS 2's environment
//! variables ([`enclave_from_env`], pure). RustDDS's `security` feature does the protocol.
//!
//! Invariant: an attacker's enclave can neither read `/gsg/drones/notify`, `/gsg/team/state` or
//! `/gsg/team/states` nor write any action topic but its own; only the world writes sensors and reads actions.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use gsg_core::{Game, Role};
use openssl::asn1::{Asn1Integer, Asn1Time};
use openssl::bn::{BigNum, MsbOption};
use openssl::ec::{EcGroup, EcKey};
use openssl::hash::MessageDigest;
use openssl::nid::Nid;
use openssl::pkcs7::{Pkcs7, Pkcs7Flags};
use openssl::pkey::{PKey, Private};
use openssl::stack::Stack;
use openssl::x509::extension::{BasicConstraints, KeyUsage};
use openssl::x509::{X509, X509Name, X509NameBuilder};

use crate::plan::PlannedNode;

/// The files of one enclave, as ROS 2 names them (rmw_dds_common's `security.cpp`; RustDDS's
/// `with_ros_default_names`).
pub const ENCLAVE_FILES: [&str; 6] =
    ["identity_ca.cert.pem", "cert.pem", "key.pem", "permissions_ca.cert.pem", "governance.p7s", "permissions.p7s"];

/// The DDS domains a keystore's documents cover: 0 to 230, as SROS2's templates (Cyclone DDS refuses a
/// governance naming a domain above 230).
pub const DOMAINS: (u16, u16) = (0, 230);

/// The DDS topics one node may publish and subscribe (glob patterns as the permissions document's
/// `<topic>` takes them: `*` matches any text, `/` included).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Access {
    pub publish: Vec<String>,
    pub subscribe: Vec<String>,
}

/// A ROS topic `/gsg/<relative>` as a DDS topic name.
fn rt(relative: &str) -> String {
    format!("rt/gsg/{relative}")
}

/// What node `name` (a node of [`crate::plan::graph`]) may publish and subscribe in `game`'s graph;
/// `None` for a name the graph has no rule for (it gets no enclave).
pub fn access(game: &Game, name: &str) -> Option<Access> {
    use gsg_msgs::topics::{
        DEPLOYMENT, DRONES_NOTIFY, DRONES_SIGNAL, EPISODE_SUMMARY, GET_DEPLOYMENT, TEAM_STATE, TEAM_STATES,
        WORLD_STATE, action, sensor,
    };
    let mut a = Access::default();
    // Every ROS 2 node: its discovery info, /rosout, parameter events and its own parameter services.
    let infra = ["ros_discovery_info".to_string(), "rt/rosout".into(), "rt/parameter_events".into()];
    a.publish.extend(infra.iter().cloned());
    a.subscribe.extend(infra.iter().cloned());
    a.publish.push(format!("rr/gsg/{name}/*"));
    a.subscribe.push(format!("rq/gsg/{name}/*"));
    // ros2-client's spinner follows /clock in every node (sim time).
    a.subscribe.push("rt/clock".into());
    let agents: Vec<String> = game.agent_ids().iter().map(|id| id.to_string()).collect();
    let service = |kind: &str, suffix: &str| format!("{kind}/gsg/{GET_DEPLOYMENT}{suffix}");
    match name {
        "world" => {
            for t in [WORLD_STATE, EPISODE_SUMMARY, DEPLOYMENT, "map", "markers"] {
                a.publish.push(rt(t));
            }
            for id in &agents {
                a.publish.push(rt(&sensor(id)));
                a.subscribe.push(rt(&action(id)));
            }
            a.publish.push(service("rq", "Request"));
            a.subscribe.push(service("rr", "Reply"));
            // The world counts its dashboards (summary readers) and waits for the allocator's
            // service in discovery only: no further reads.
        }
        "allocator" => {
            a.subscribe.push(service("rq", "Request"));
            a.publish.push(service("rr", "Reply"));
        }
        "clock" => {
            a.subscribe.push(rt(WORLD_STATE));
            a.publish.push("rt/clock".into());
        }
        // The team relay: the defenders' team states in, the team's sample out.
        crate::plan::RELAY => {
            a.subscribe.push(rt(TEAM_STATE));
            a.publish.push(rt(TEAM_STATES));
        }
        // Trusted observers: every gsg topic and /clock, writing none.
        "recorder" | "foxglove" => a.subscribe.push("rt/gsg/*".into()),
        _ => {
            let id = game.agent_ids().into_iter().find(|id| id.to_string() == name)?;
            a.subscribe.push(rt(&sensor(name)));
            a.publish.push(rt(&action(name)));
            match id.role {
                Role::Drone => {
                    for t in [TEAM_STATE, DRONES_SIGNAL, DRONES_NOTIFY] {
                        a.publish.push(rt(t));
                        a.subscribe.push(rt(t));
                    }
                    a.subscribe.push(rt(TEAM_STATES));
                }
                Role::Ranger => {
                    a.publish.push(rt(TEAM_STATE));
                    for t in [TEAM_STATE, TEAM_STATES, DRONES_SIGNAL, DRONES_NOTIFY] {
                        a.subscribe.push(rt(t));
                    }
                }
                // The attacker sees a signal (it may flee) and nothing of the defenders' team.
                Role::Attacker => a.subscribe.push(rt(DRONES_SIGNAL)),
            }
        }
    }
    Some(a)
}

/// The enclave (ROS 2's security enclave path) of node `name`: `/gsg/<name>`.
pub fn enclave_of(name: &str) -> String {
    format!("{}/{name}", gsg_msgs::topics::NAMESPACE)
}

/// The subject name of an enclave's identity certificate (SROS2: the common name is the enclave).
pub fn subject_of(enclave: &str) -> String {
    format!("CN={enclave}")
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

fn domains_xml(indent: &str) -> String {
    format!(
        "{indent}<domains>\n{indent}  <id_range>\n{indent}    <min>{}</min>\n{indent}    <max>{}</max>\n{indent}  </id_range>\n{indent}</domains>\n",
        DOMAINS.0, DOMAINS.1
    )
}

/// The domain governance document: only authenticated participants join (join access control);
/// discovery and liveliness encrypted; on every topic read and write access controlled, each
/// payload encrypted (`data_protection_kind ENCRYPT`) and each DATA submessage encrypted again
/// with its writer's key, which only the readers the grants allow receive
/// (`metadata_protection_kind ENCRYPT`); every RTPS message signed: SROS2's default governance.
/// The payload encryption needs the vendored RustDDS's
/// padding fix (third_party/patches/rustdds-0.15.1-payload-padding.diff).
pub fn governance_xml() -> String {
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    s.push_str("<dds xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" xsi:noNamespaceSchemaLocation=\"http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd\">\n");
    s.push_str("  <domain_access_rules>\n    <domain_rule>\n");
    s.push_str(&domains_xml("      "));
    s.push_str(
        "      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>SIGN</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
",
    );
    s
}

/// The permissions document of one enclave: `access` allowed, everything else denied, valid
/// from `not_before` to `not_after` (`YYYY-MM-DDThh:mm:ss`, UTC).
pub fn permissions_xml(enclave: &str, access: &Access, not_before: &str, not_after: &str) -> String {
    let topics = |kind: &str, list: &[String]| {
        let mut t = format!("        <{kind}>\n          <topics>\n");
        for topic in list {
            let _ = writeln!(t, "            <topic>{}</topic>", xml_escape(topic));
        }
        let _ = writeln!(t, "          </topics>\n        </{kind}>");
        t
    };
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    s.push_str("<dds xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" xsi:noNamespaceSchemaLocation=\"http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd\">\n");
    s.push_str("  <permissions>\n");
    let _ = writeln!(s, "    <grant name=\"{}\">", xml_escape(enclave));
    let _ = writeln!(s, "      <subject_name>{}</subject_name>", xml_escape(&subject_of(enclave)));
    let _ = writeln!(
        s,
        "      <validity>\n        <not_before>{not_before}</not_before>\n        <not_after>{not_after}</not_after>\n      </validity>"
    );
    s.push_str("      <allow_rule>\n");
    s.push_str(&domains_xml("        "));
    s.push_str(&topics("publish", &access.publish));
    s.push_str(&topics("subscribe", &access.subscribe));
    s.push_str("      </allow_rule>\n      <default>DENY</default>\n    </grant>\n  </permissions>\n</dds>\n");
    s
}

/// Errors of the keystore and of a node's security settings.
#[derive(Debug, thiserror::Error)]
pub enum SecurityError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{what}: {source}")]
    Crypto { what: String, source: openssl::error::ErrorStack },
    #[error("{0}")]
    Setting(String),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SecurityError + '_ {
    move |source| SecurityError::Io { path: path.to_path_buf(), source }
}

fn crypto(what: &str) -> impl FnOnce(openssl::error::ErrorStack) -> SecurityError + '_ {
    move |source| SecurityError::Crypto { what: what.to_string(), source }
}

/// A certificate authority of the keystore: its self-signed certificate and key.
struct Ca {
    cert: X509,
    key: PKey<Private>,
}

fn new_key() -> Result<PKey<Private>, SecurityError> {
    let group = EcGroup::from_curve_name(Nid::X9_62_PRIME256V1).map_err(crypto("the P-256 curve"))?;
    let ec = EcKey::generate(&group).map_err(crypto("an EC key"))?;
    PKey::from_ec_key(ec).map_err(crypto("an EC key"))
}

fn name(common: &str) -> Result<X509Name, SecurityError> {
    let mut b = X509NameBuilder::new().map_err(crypto("a subject name"))?;
    b.append_entry_by_nid(Nid::COMMONNAME, common).map_err(crypto("a subject name"))?;
    Ok(b.build())
}

fn serial() -> Result<Asn1Integer, SecurityError> {
    let mut bn = BigNum::new().map_err(crypto("a serial number"))?;
    bn.rand(120, MsbOption::MAYBE_ZERO, false).map_err(crypto("a serial number"))?;
    bn.to_asn1_integer().map_err(crypto("a serial number"))
}

/// Signs a certificate for `key` named `subject` with `issuer` (`None`: self-signed CA).
fn certificate(
    subject: &str,
    key: &PKey<Private>,
    issuer: Option<&Ca>,
    days: u32,
    now: i64,
) -> Result<X509, SecurityError> {
    let what = format!("the certificate of {subject}");
    let e = |s: openssl::error::ErrorStack| SecurityError::Crypto { what: what.clone(), source: s };
    let mut b = X509::builder().map_err(e)?;
    b.set_version(2).map_err(e)?;
    let sn = serial()?;
    b.set_serial_number(&sn).map_err(e)?;
    let subject_name = name(subject)?;
    b.set_subject_name(&subject_name).map_err(e)?;
    match issuer {
        Some(ca) => b.set_issuer_name(ca.cert.subject_name()).map_err(e)?,
        None => b.set_issuer_name(&subject_name).map_err(e)?,
    }
    // Valid from a day back (clocks of several hosts differ a little).
    let (from, until) = (
        Asn1Time::from_unix(now - 86_400).map_err(e)?,
        Asn1Time::from_unix(now + i64::from(days) * 86_400).map_err(e)?,
    );
    b.set_not_before(&from).map_err(e)?;
    b.set_not_after(&until).map_err(e)?;
    b.set_pubkey(key).map_err(e)?;
    if issuer.is_none() {
        b.append_extension(BasicConstraints::new().critical().ca().build().map_err(e)?).map_err(e)?;
        // digitalSignature too: the permissions CA signs the S/MIME documents itself.
        b.append_extension(
            KeyUsage::new().critical().key_cert_sign().crl_sign().digital_signature().build().map_err(e)?,
        )
        .map_err(e)?;
    } else {
        b.append_extension(BasicConstraints::new().build().map_err(e)?).map_err(e)?;
        b.append_extension(KeyUsage::new().critical().digital_signature().build().map_err(e)?).map_err(e)?;
    }
    let signer = issuer.map(|c| &c.key).unwrap_or(key);
    b.sign(signer, MessageDigest::sha256()).map_err(e)?;
    Ok(b.build())
}

/// `document` signed by `ca` as S/MIME (multipart/signed, the signer's certificate included), as
/// `openssl smime -sign -text` writes it: the format DDS Security's documents take.
fn smime_sign(ca: &Ca, document: &str, what: &str) -> Result<Vec<u8>, SecurityError> {
    let flags = Pkcs7Flags::DETACHED | Pkcs7Flags::TEXT;
    let certs = Stack::new().map_err(crypto(what))?;
    let p7 = Pkcs7::sign(&ca.cert, &ca.key, &certs, document.as_bytes(), flags).map_err(crypto(what))?;
    p7.to_smime(document.as_bytes(), flags).map_err(crypto(what))
}

fn write(path: &Path, bytes: &[u8], secret: bool) -> Result<(), SecurityError> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let mut o = std::fs::OpenOptions::new();
    o.write(true).create(true).truncate(true).mode(if secret { 0o600 } else { 0o644 });
    let mut f = o.open(path).map_err(io(path))?;
    f.write_all(bytes).map_err(io(path))
}

fn read(path: &Path) -> Result<Vec<u8>, SecurityError> {
    std::fs::read(path).map_err(io(path))
}

fn load_or_create_ca(
    dir: &Path,
    stem: &str,
    days: u32,
    now: i64,
    created: &mut Vec<PathBuf>,
) -> Result<Ca, SecurityError> {
    let cert_path = dir.join("public").join(format!("{stem}.cert.pem"));
    let key_path = dir.join("private").join(format!("{stem}.key.pem"));
    if cert_path.is_file() && key_path.is_file() {
        let what = format!("{} or {}", cert_path.display(), key_path.display());
        let cert = X509::from_pem(&read(&cert_path)?).map_err(crypto(&what))?;
        let key = PKey::private_key_from_pem(&read(&key_path)?).map_err(crypto(&what))?;
        return Ok(Ca { cert, key });
    }
    let key = new_key()?;
    let cert = certificate(&format!("gsg {}", stem.replace('_', " ")), &key, None, days, now)?;
    write(&cert_path, &cert.to_pem().map_err(crypto("a CA certificate"))?, false)?;
    write(&key_path, &key.private_key_to_pem_pkcs8().map_err(crypto("a CA key"))?, true)?;
    created.push(cert_path);
    Ok(Ca { cert, key })
}

/// What [`create_keystore`] did.
#[derive(Debug, Default)]
pub struct KeystoreReport {
    /// CA certificates created (empty when the keystore's CAs were reused).
    pub cas_created: Vec<PathBuf>,
    /// Enclaves written (node name, folder).
    pub enclaves: Vec<(String, PathBuf)>,
}

/// `YYYY-MM-DDThh:mm:ss` (UTC) of `t` seconds since the epoch.
pub fn iso_utc(t: i64) -> String {
    let days = t.div_euclid(86_400);
    let secs = t.rem_euclid(86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}", secs / 3600, secs % 3600 / 60, secs % 60)
}

/// Writes (or completes) the keystore `dir` for the nodes `nodes` of `game`'s graph: `public/` and
/// `private/` with an identity CA and a permissions CA (reused when present), `enclaves/governance.xml`
/// and `.p7s`, and `enclaves/gsg/<node>/` with the six files of [`ENCLAVE_FILES`] plus
/// `permissions.xml`. Enclaves are always rewritten, so a keystore follows the graph it is made for.
/// `now` (seconds since the epoch) starts the documents' validity, which lasts `days`.
pub fn create_keystore(
    dir: &Path,
    game: &Game,
    nodes: &[PlannedNode],
    days: u32,
    now: i64,
) -> Result<KeystoreReport, SecurityError> {
    for sub in ["public", "private", "enclaves"] {
        let p = dir.join(sub);
        std::fs::create_dir_all(&p).map_err(io(&p))?;
    }
    let mut report = KeystoreReport::default();
    let identity_ca = load_or_create_ca(dir, "identity_ca", days, now, &mut report.cas_created)?;
    let permissions_ca = load_or_create_ca(dir, "permissions_ca", days, now, &mut report.cas_created)?;
    let governance = governance_xml();
    let enclaves = dir.join("enclaves");
    write(&enclaves.join("governance.xml"), governance.as_bytes(), false)?;
    let governance_p7s = smime_sign(&permissions_ca, &governance, "signing the governance")?;
    write(&enclaves.join("governance.p7s"), &governance_p7s, false)?;
    let identity_pem = identity_ca.cert.to_pem().map_err(crypto("the identity CA"))?;
    let permissions_pem = permissions_ca.cert.to_pem().map_err(crypto("the permissions CA"))?;
    let (not_before, not_after) = (iso_utc(now - 86_400), iso_utc(now + i64::from(days) * 86_400));
    for n in nodes {
        let Some(acc) = access(game, &n.name) else { continue };
        let enclave = enclave_of(&n.name);
        let folder = enclaves.join(enclave.trim_start_matches('/'));
        std::fs::create_dir_all(&folder).map_err(io(&folder))?;
        let key = new_key()?;
        let cert = certificate(&enclave, &key, Some(&identity_ca), days, now)?;
        let permissions = permissions_xml(&enclave, &acc, &not_before, &not_after);
        let signed = smime_sign(&permissions_ca, &permissions, &format!("signing the permissions of {enclave}"))?;
        write(&folder.join("identity_ca.cert.pem"), &identity_pem, false)?;
        write(&folder.join("permissions_ca.cert.pem"), &permissions_pem, false)?;
        write(&folder.join("governance.p7s"), &governance_p7s, false)?;
        write(&folder.join("cert.pem"), &cert.to_pem().map_err(crypto("a node certificate"))?, false)?;
        write(&folder.join("key.pem"), &key.private_key_to_pem_pkcs8().map_err(crypto("a node key"))?, true)?;
        write(&folder.join("permissions.xml"), permissions.as_bytes(), false)?;
        write(&folder.join("permissions.p7s"), &signed, false)?;
        report.enclaves.push((n.name.clone(), folder));
    }
    Ok(report)
}

/// Signs `permissions.xml` of an enclave folder and the governance again with another permissions
/// CA (`ca_dir`'s `public/permissions_ca.cert.pem` and `private/permissions_ca.key.pem`, made when
/// missing), and makes that CA the enclave's own: a participant whose grant the graph's CA did not
/// sign (tests: a forged grant, which its own checks accept and every graph node refuses).
pub fn resign_permissions(enclave_dir: &Path, ca_dir: &Path, now: i64) -> Result<(), SecurityError> {
    for sub in ["public", "private"] {
        let p = ca_dir.join(sub);
        std::fs::create_dir_all(&p).map_err(io(&p))?;
    }
    let mut created = Vec::new();
    let ca = load_or_create_ca(ca_dir, "permissions_ca", 30, now, &mut created)?;
    let xml = String::from_utf8_lossy(&read(&enclave_dir.join("permissions.xml"))?).into_owned();
    let signed = smime_sign(&ca, &xml, "signing permissions")?;
    write(&enclave_dir.join("permissions.p7s"), &signed, false)?;
    // The governance too, or the participant's own check of its documents fails first.
    let governance = smime_sign(&ca, &governance_xml(), "signing the governance")?;
    write(&enclave_dir.join("governance.p7s"), &governance, false)?;
    write(&enclave_dir.join("permissions_ca.cert.pem"), &ca.cert.to_pem().map_err(crypto("a CA"))?, false)?;
    Ok(())
}

/// Whether `ROS_SECURITY_ENABLE`'s value turns DDS Security on (ROS 2: `true`, any case).
pub fn security_enabled(value: Option<&str>) -> bool {
    value.is_some_and(|v| v.trim().eq_ignore_ascii_case("true"))
}

/// Where a node's security settings come from: ROS 2's variables, read through `var`.
/// `ROS_SECURITY_ENABLE=true` turns security on; the enclave is `ROS_SECURITY_ENCLAVE_OVERRIDE`
/// or the node's own (`/gsg/<node>`), under `$ROS_SECURITY_KEYSTORE/enclaves`. With
/// `ROS_SECURITY_STRATEGY=Enforce` a missing enclave file is an error; otherwise (ROS 2's
/// Permissive) the node runs unsecured and says so. `Ok(None)`: unsecured.
pub fn enclave_from_env(
    node: &str,
    var: impl Fn(&str) -> Option<String>,
    exists: impl Fn(&Path) -> bool,
) -> Result<Option<PathBuf>, SecurityError> {
    if !security_enabled(var("ROS_SECURITY_ENABLE").as_deref()) {
        return Ok(None);
    }
    let enforce = var("ROS_SECURITY_STRATEGY").map(|v| v.trim() == "Enforce").unwrap_or(false);
    let keystore = var("ROS_SECURITY_KEYSTORE").filter(|k| !k.trim().is_empty()).ok_or_else(|| {
        SecurityError::Setting("ROS_SECURITY_ENABLE=true but ROS_SECURITY_KEYSTORE is not set (a keystore folder: gsg security keystore DIR)".into())
    })?;
    let enclave =
        var("ROS_SECURITY_ENCLAVE_OVERRIDE").filter(|e| !e.trim().is_empty()).unwrap_or_else(|| enclave_of(node));
    if !enclave.starts_with('/') || enclave.split('/').any(|p| p == "..") {
        return Err(SecurityError::Setting(format!(
            "ROS_SECURITY_ENCLAVE_OVERRIDE={enclave:?}: an enclave is an absolute path like /gsg/{node}"
        )));
    }
    let dir = Path::new(&keystore).join("enclaves").join(enclave.trim_start_matches('/'));
    match ENCLAVE_FILES.iter().map(|f| dir.join(f)).find(|p| !exists(p)) {
        None => Ok(Some(dir)),
        Some(missing) if enforce => Err(SecurityError::Setting(format!(
            "ROS_SECURITY_STRATEGY=Enforce: enclave {enclave} has no {} (make the keystore with gsg security keystore {keystore})",
            missing.display()
        ))),
        Some(_) => Ok(None),
    }
}

/// The environment `gsg launch --secure KEYSTORE` gives node `name`.
pub fn launch_env(keystore: &Path, name: &str) -> Vec<(String, String)> {
    vec![
        ("ROS_SECURITY_KEYSTORE".into(), keystore.display().to_string()),
        ("ROS_SECURITY_ENABLE".into(), "true".into()),
        ("ROS_SECURITY_STRATEGY".into(), "Enforce".into()),
        ("ROS_SECURITY_ENCLAVE_OVERRIDE".into(), enclave_of(name)),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn game() -> std::sync::Arc<Game> {
        gsg_scenario::load("ms-10").unwrap().game
    }

    #[test]
    fn attackers_read_neither_notify_nor_team_state_and_write_only_their_action() {
        let g = game();
        let a = access(&g, "attacker_0").unwrap();
        assert!(!a.subscribe.iter().any(|t| t.contains("notify") || t.contains("team/state")));
        // Its only pattern is its own parameter services.
        let patterns: Vec<_> = a.subscribe.iter().filter(|t| t.contains('*')).collect();
        assert_eq!(patterns, vec!["rq/gsg/attacker_0/*"]);
        assert!(a.subscribe.contains(&"rt/gsg/drones/signal".to_string()));
        let writes: Vec<_> = a.publish.iter().filter(|t| t.starts_with("rt/gsg/")).collect();
        assert_eq!(writes, vec!["rt/gsg/attacker_0/action"]);
    }

    #[test]
    fn only_the_team_relay_writes_team_states_and_only_defenders_read_them() {
        let g = game();
        let relay = access(&g, crate::plan::RELAY).unwrap();
        let gsg = |v: &[String]| v.iter().filter(|t| t.starts_with("rt/gsg/")).cloned().collect::<Vec<_>>();
        assert_eq!(gsg(&relay.publish), ["rt/gsg/team/states"]);
        assert_eq!(gsg(&relay.subscribe), ["rt/gsg/team/state"]);
        for id in g.agent_ids() {
            let a = access(&g, &id.to_string()).unwrap();
            assert!(!a.publish.iter().any(|t| t.ends_with("team/states")), "{id}");
            let reads = a.subscribe.iter().any(|t| t.ends_with("team/states"));
            assert_eq!(reads, id.role != Role::Attacker, "{id}");
        }
    }

    #[test]
    fn only_the_world_writes_sensors_and_reads_actions() {
        let g = game();
        for n in ["world", "allocator", "clock", "recorder", "team_relay", "drone_0", "ranger_1", "attacker_1"] {
            let a = access(&g, n).unwrap();
            let writes_sensor = a.publish.iter().any(|t| t.ends_with("/sensor"));
            let reads_action = a.subscribe.iter().any(|t| t.ends_with("/action"));
            assert_eq!(writes_sensor, n == "world", "{n}");
            assert_eq!(reads_action, n == "world", "{n}");
        }
        assert_eq!(access(&g, "drone_9"), None);
        // Rangers hear the drones but do not speak for them.
        let r = access(&g, "ranger_0").unwrap();
        assert!(r.subscribe.contains(&"rt/gsg/drones/notify".to_string()));
        assert!(!r.publish.iter().any(|t| t.contains("drones/")));
    }

    #[test]
    fn documents_name_the_enclave_and_every_rule() {
        let g = game();
        let x = permissions_xml(
            "/gsg/drone_0",
            &access(&g, "drone_0").unwrap(),
            "2026-01-01T00:00:00",
            "2027-01-01T00:00:00",
        );
        assert!(x.contains("<subject_name>CN=/gsg/drone_0</subject_name>"));
        assert!(x.contains("<topic>rt/gsg/drone_0/action</topic>"));
        assert!(x.contains("<default>DENY</default>"));
        let gov = governance_xml();
        assert!(gov.contains("<enable_join_access_control>true</enable_join_access_control>"));
        assert!(gov.contains("<allow_unauthenticated_participants>false</allow_unauthenticated_participants>"));
        assert!(gov.contains("<metadata_protection_kind>ENCRYPT</metadata_protection_kind>"));
        assert!(gov.contains("<data_protection_kind>ENCRYPT</data_protection_kind>"));
        assert!(gov.contains("<discovery_protection_kind>ENCRYPT</discovery_protection_kind>"));
    }

    #[test]
    fn iso_dates() {
        assert_eq!(iso_utc(0), "1970-01-01T00:00:00");
        assert_eq!(iso_utc(1_797_638_400), "2026-12-19T00:00:00");
        assert_eq!(iso_utc(951_786_061), "2000-02-29T01:01:01");
    }

    #[test]
    fn a_node_finds_its_enclave_from_ros_variables() {
        fn env<'a>(pairs: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
            move |k: &str| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
        }
        let all = |_: &Path| true;
        let none = |_: &Path| false;
        assert!(enclave_from_env("world", env(&[] as &[(&str, &str)]), all).unwrap().is_none());
        let on = [("ROS_SECURITY_ENABLE", "true"), ("ROS_SECURITY_KEYSTORE", "/k")];
        assert_eq!(enclave_from_env("world", env(&on), all).unwrap(), Some(PathBuf::from("/k/enclaves/gsg/world")));
        let over = [
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_KEYSTORE", "/k"),
            ("ROS_SECURITY_ENCLAVE_OVERRIDE", "/gsg/drone_1"),
        ];
        assert_eq!(enclave_from_env("world", env(&over), all).unwrap(), Some(PathBuf::from("/k/enclaves/gsg/drone_1")));
        // Permissive: missing files run unsecured; Enforce: an error naming the file.
        assert!(enclave_from_env("world", env(&on), none).unwrap().is_none());
        let enforce =
            [("ROS_SECURITY_ENABLE", "true"), ("ROS_SECURITY_KEYSTORE", "/k"), ("ROS_SECURITY_STRATEGY", "Enforce")];
        let e = enclave_from_env("world", env(&enforce), none).unwrap_err().to_string();
        assert!(e.contains("/k/enclaves/gsg/world/identity_ca.cert.pem"), "{e}");
        assert!(enclave_from_env("world", env(&[("ROS_SECURITY_ENABLE", "true")]), all).is_err());
        let bad = [
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_KEYSTORE", "/k"),
            ("ROS_SECURITY_ENCLAVE_OVERRIDE", "/../x"),
        ];
        assert!(enclave_from_env("world", env(&bad), all).is_err());
    }

    #[test]
    fn a_keystore_has_every_enclave_file_signed_by_its_cas() {
        let g = game();
        let dir = std::env::temp_dir().join(format!("gsg-keystore-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let o = crate::plan::GraphOptions { scenario: "ms-10".into(), episodes: 1, ..Default::default() };
        let nodes = crate::plan::graph(&g, &o);
        let r = create_keystore(&dir, &g, &nodes, 30, 1_797_724_800).unwrap();
        assert_eq!(r.cas_created.len(), 2);
        assert_eq!(r.enclaves.len(), nodes.len());
        let ca = X509::from_pem(&std::fs::read(dir.join("public/identity_ca.cert.pem")).unwrap()).unwrap();
        for (name, folder) in &r.enclaves {
            for f in ENCLAVE_FILES {
                assert!(folder.join(f).is_file(), "{name}: {f}");
            }
            let cert = X509::from_pem(&std::fs::read(folder.join("cert.pem")).unwrap()).unwrap();
            assert!(cert.verify(&ca.public_key().unwrap()).unwrap(), "{name}");
            let smime = std::fs::read(folder.join("permissions.p7s")).unwrap();
            assert!(String::from_utf8_lossy(&smime).contains("multipart/signed"));
        }
        // A second run reuses the CAs.
        let again = create_keystore(&dir, &g, &nodes, 30, 1_797_724_800).unwrap();
        assert!(again.cas_created.is_empty());
        let ca2 = X509::from_pem(&std::fs::read(dir.join("public/identity_ca.cert.pem")).unwrap()).unwrap();
        assert_eq!(ca.to_der().unwrap(), ca2.to_der().unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
