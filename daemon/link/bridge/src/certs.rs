//! The lab's certificates (`teleop-link certs`), and the check at start that a station's files
//! are what `[link]` says they are.

use anyhow::{bail, Context, Result};
use rcgen::{BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair, KeyUsagePurpose, SanType};
use shm_types::ConfigError;
use std::net::IpAddr;
use std::path::Path;
use teleop_link::channels::Side;
use teleop_link::config::LinkConfig;

/// Years a lab's certificates are valid from the start of this year.
const YEARS: i32 = 10;

fn this_year() -> i32 {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    1970 + (secs / 31_556_952) as i32
}

fn validity(p: &mut CertificateParams) {
    let y = this_year();
    p.not_before = rcgen::date_time_ymd(y, 1, 1);
    p.not_after = rcgen::date_time_ymd(y + YEARS, 1, 1);
}

fn write(dir: &Path, name: &str, text: &str, secret: bool) -> Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let path = dir.join(name);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(if secret { 0o600 } else { 0o644 })
        .open(&path)
        .with_context(|| format!("writing {} (it must not exist yet)", path.display()))?;
    f.write_all(text.as_bytes())?;
    Ok(())
}

/// Makes `ca.pem`/`ca.key` and, for each station, `<side>.pem`/`<side>.key` signed by that CA,
/// in `dir`. The robot's certificate names `robot_hosts` (IP addresses or DNS names), the
/// addresses the operator's bridge connects to; the operator's names its common name.
pub fn make(dir: &Path, operator_cn: &str, robot_cn: &str, robot_hosts: &[String]) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut ca = CertificateParams::new(Vec::<String>::new())?;
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.distinguished_name.push(DnType::CommonName, "teleop link CA");
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::DigitalSignature, KeyUsagePurpose::CrlSign];
    validity(&mut ca);
    let ca_key = KeyPair::generate()?;
    let ca_cert = ca.self_signed(&ca_key)?;
    write(dir, "ca.pem", &ca_cert.pem(), false)?;
    write(dir, "ca.key", &ca_key.serialize_pem(), true)?;
    let issuer = Issuer::new(ca, ca_key);
    station(dir, &issuer, Side::Operator.name(), operator_cn, &[operator_cn.to_owned()])?;
    station(dir, &issuer, Side::Robot.name(), robot_cn, robot_hosts)
}

/// One more station's `<file>.pem`/`.key` (common name `cn`), signed by the CA in `dir`: a
/// second operator's station, or (in the tests) an identity the access rule does not admit.
pub fn add(dir: &Path, file: &str, cn: &str, hosts: &[String]) -> Result<()> {
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).with_context(|| format!("reading {}", dir.join(f).display()));
    let key = KeyPair::from_pem(&read("ca.key")?).context("ca.key")?;
    let issuer = Issuer::from_ca_cert_pem(&read("ca.pem")?, key).context("ca.pem")?;
    for ext in ["pem", "key"] {
        if dir.join(format!("{file}.{ext}")).exists() {
            bail!("{}.{ext} exists in {}", file, dir.display());
        }
    }
    station(dir, &issuer, file, cn, hosts)
}

fn station(dir: &Path, issuer: &Issuer<'_, KeyPair>, file: &str, cn: &str, hosts: &[String]) -> Result<()> {
    let mut p = CertificateParams::new(Vec::<String>::new())?;
    p.distinguished_name.push(DnType::CommonName, cn);
    for h in hosts {
        p.subject_alt_names.push(match h.parse::<IpAddr>() {
            Ok(ip) => SanType::IpAddress(ip),
            Err(_) => SanType::DnsName(h.as_str().try_into().with_context(|| format!("`{h}` is neither an IP address nor a DNS name"))?),
        });
    }
    p.use_authority_key_identifier_extension = true;
    p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    // both: QUIC makes the robot the server and the operator the client, and a lab may swap
    p.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
    validity(&mut p);
    let key = KeyPair::generate()?;
    let cert = p.signed_by(&key, issuer)?;
    write(dir, &format!("{file}.pem"), &cert.pem(), false)?;
    write(dir, &format!("{file}.key"), &key.serialize_pem(), true)
}

fn read(key: &str, path: &str) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|e| ConfigError::new(key, format!("cannot read `{path}`: {e}")))
}

fn pem_der(key: &str, path: &str, text: &str) -> Result<Vec<u8>, ConfigError> {
    let (_, pem) = x509_parser::pem::parse_x509_pem(text.as_bytes()).map_err(|e| ConfigError::new(key, format!("`{path}` is not a PEM certificate: {e}")))?;
    Ok(pem.contents)
}

/// The subject common name of a DER certificate.
fn common_name(der: &[u8]) -> Option<String> {
    let (_, c) = x509_parser::parse_x509_certificate(der).ok()?;
    let cn = c.subject().iter_common_name().next().and_then(|a| a.as_str().ok()).map(str::to_owned);
    cn
}

/// Checks this station's files before Zenoh sees them: each exists and parses, the key is the
/// certificate's, the certificate carries the configured common name and was issued by the CA.
/// The error names the key of `[link]` to fix.
pub fn check(cfg: &LinkConfig, side: Side) -> Result<(), ConfigError> {
    let s = cfg.station(side);
    let n = side.name();
    let (k_cert, k_key) = (format!("link.{n}.certificate"), format!("link.{n}.private_key"));
    let ca_text = read("link.ca", &cfg.ca)?;
    let ca_der = pem_der("link.ca", &cfg.ca, &ca_text)?;
    let (_, ca) = x509_parser::parse_x509_certificate(&ca_der).map_err(|e| ConfigError::new("link.ca", format!("`{}`: {e}", cfg.ca)))?;
    let cert_text = read(&k_cert, &s.certificate)?;
    let cert_der = pem_der(&k_cert, &s.certificate, &cert_text)?;
    let (_, cert) = x509_parser::parse_x509_certificate(&cert_der).map_err(|e| ConfigError::new(k_cert.clone(), format!("`{}`: {e}", s.certificate)))?;
    let key_text = read(&k_key, &s.private_key)?;
    let key = KeyPair::from_pem(&key_text).map_err(|e| ConfigError::new(k_key.clone(), format!("`{}` is not a PEM private key: {e}", s.private_key)))?;
    if rcgen::PublicKeyData::der_bytes(&key) != cert.public_key().subject_public_key.data.as_ref() {
        return Err(ConfigError::new(k_key, format!("`{}` is not the key of `{}`", s.private_key, s.certificate)));
    }
    let cn = common_name(&cert_der);
    if cn.as_deref() != Some(s.common_name.as_str()) {
        return Err(ConfigError::new(
            format!("link.{n}.common_name"),
            format!("`{}` names {cn:?}, not `{}`: the other station's access rule would not know it", s.certificate, s.common_name),
        ));
    }
    if cert.issuer() != ca.subject() || cert.verify_signature(Some(ca.public_key())).is_err() {
        return Err(ConfigError::new(k_cert, format!("`{}` was not issued by the CA in `{}`", s.certificate, cfg.ca)));
    }
    Ok(())
}

/// Refuses to make certificates over existing ones.
pub fn refuse_existing(dir: &Path) -> Result<()> {
    for f in ["ca.pem", "ca.key", "operator.pem", "operator.key", "robot.pem", "robot.key"] {
        if dir.join(f).exists() {
            bail!("{} exists: keep the lab's certificates, or choose another --out", dir.join(f).display());
        }
    }
    Ok(())
}
