//! `puzzle certs`: a swarm's certificate authority and one key and certificate per role
//! (world, coordinator, observer, one agent per robot, one bridge per host), and the roster
//! (`swarm.toml`) that tells every session which role may say what. See ARCHITECTURE.md,
//! "Trust across hosts".
//!
//! Everything is made in memory first and written only when every file can be: existing files
//! are refused without `--force`, and the files appear by rename, so a failure leaves no half of
//! a set behind.

use crate::input::Failure;
use puzzle_transport::secure::{CA_FILE, ROSTER_FILE, Role, Roster};
use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// What `puzzle certs` is told.
#[derive(Debug, Clone)]
pub struct CertsOptions {
    pub out: PathBuf,
    /// The robots' ids: `1-4`, `1,2,5` or both (`1-3,7`).
    pub robots: String,
    /// One per host with a bridge: `LABEL=ROLE,ROLE,…`, each role `world`, `coordinator`,
    /// `observer` or a robot id.
    pub hosts: Vec<String>,
    pub force: bool,
}

/// The ids of `1-4,7`, in the order given; refuses an empty list, a backwards range and an id
/// given twice.
pub fn parse_robots(spec: &str) -> Result<Vec<u32>, String> {
    let mut ids = Vec::new();
    for part in spec.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let id = |s: &str| {
            s.trim()
                .parse::<u32>()
                .map_err(|_| format!("{s:?} is not a robot id"))
        };
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (id(a)?, id(b)?);
                if a > b || b - a >= 10_000 {
                    return Err(format!("{part}: not a range of at most 10 000 robots"));
                }
                ids.extend(a..=b);
            }
            None => ids.push(id(part)?),
        }
    }
    if ids.is_empty() {
        return Err("no robot (give ids such as 1-4 or 1,2,3)".into());
    }
    let mut seen = std::collections::BTreeSet::new();
    if let Some(dup) = ids.iter().find(|&&k| !seen.insert(k)) {
        return Err(format!("robot {dup} is given twice"));
    }
    Ok(ids)
}

/// One `LABEL=ROLE,…` as the roster writes it: the label and its roles' common names.
pub fn parse_host(spec: &str) -> Result<(String, Vec<String>), String> {
    let (label, roles) = spec.split_once('=').ok_or_else(|| {
        format!("{spec:?}: give LABEL=ROLE,ROLE,… (e.g. base=world,coordinator,1,2)")
    })?;
    let roles = roles
        .split(',')
        .map(str::trim)
        .filter(|r| !r.is_empty())
        .map(|r| match r.parse::<u32>() {
            Ok(k) => Role::Agent(k).common_name(),
            Err(_) => r.to_string(),
        })
        .collect();
    Ok((label.trim().to_string(), roles))
}

/// The roster the options describe, checked.
pub fn roster(o: &CertsOptions) -> Result<Roster, Failure> {
    let robots =
        parse_robots(&o.robots).map_err(|e| Failure::bad_input(format!("--robots: {e}")))?;
    let mut hosts = BTreeMap::new();
    for spec in &o.hosts {
        let (label, roles) =
            parse_host(spec).map_err(|e| Failure::bad_input(format!("--host: {e}")))?;
        if hosts.insert(label.clone(), roles).is_some() {
            return Err(Failure::bad_input(format!(
                "--host: {label} is given twice"
            )));
        }
    }
    let r = Roster { robots, hosts };
    r.check()
        .map_err(|e| Failure::bad_input(format!("--host / --robots: {e}")))?;
    Ok(r)
}

/// A file to write: its name, its text, and whether it is a private key (owner-only).
pub struct OutFile {
    pub name: String,
    pub text: String,
    pub secret: bool,
}

/// The CA and every role's key and certificate, and the roster, as files (fresh keys each
/// call: ECDSA P-256, what rustls verifies fastest).
pub fn make(roster: &Roster) -> Result<Vec<OutFile>, rcgen::Error> {
    let ca_key = KeyPair::generate()?;
    let mut ca = CertificateParams::new(Vec::<String>::new())?;
    ca.distinguished_name
        .push(DnType::CommonName, "puzzleswarm swarm CA");
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
    let ca_cert = ca.self_signed(&ca_key)?;
    let mut files = vec![
        OutFile {
            name: CA_FILE.into(),
            text: ca_cert.pem(),
            secret: false,
        },
        OutFile {
            name: "ca.key".into(),
            text: ca_key.serialize_pem(),
            secret: true,
        },
    ];
    let issuer = Issuer::new(ca, ca_key);
    for role in roster.roles() {
        let cn = role.common_name();
        let key = KeyPair::generate()?;
        // The name is also a DNS name so that tools that insist on one find it; zenoh checks
        // the common name (access control), not the address (see `verify_name_on_connect`).
        let mut p = CertificateParams::new(vec![cn.clone()])?;
        p.distinguished_name.push(DnType::CommonName, cn.clone());
        p.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        // Every session both listens and connects with the same certificate.
        p.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        let cert = p.signed_by(&key, &issuer)?;
        files.push(OutFile {
            name: format!("{cn}.pem"),
            text: cert.pem(),
            secret: false,
        });
        files.push(OutFile {
            name: format!("{cn}.key"),
            text: key.serialize_pem(),
            secret: true,
        });
    }
    files.push(OutFile {
        name: ROSTER_FILE.into(),
        text: format!(
            "# The swarm's roles, written by `puzzle certs`: every session with --tls reads it to\n\
             # know what each certificate may say. The same file on every host.\n{}",
            toml::to_string(roster).expect("a roster serialises")
        ),
        secret: false,
    });
    Ok(files)
}

/// Writes `files` into `dir` (made if missing), all or none: existing ones are refused unless
/// `force`; each is written under a temporary name and renamed once all are written.
pub fn write_all(dir: &Path, files: &[OutFile], force: bool) -> Result<(), Failure> {
    let io = |what: &str, p: &Path, e: std::io::Error| {
        Failure::bad_input(format!("{}: cannot {what}: {e}", p.display()))
    };
    std::fs::create_dir_all(dir).map_err(|e| io("create the directory", dir, e))?;
    let existing: Vec<&str> = files
        .iter()
        .filter(|f| dir.join(&f.name).exists())
        .map(|f| f.name.as_str())
        .collect();
    if !existing.is_empty() && !force {
        return Err(Failure::bad_input(format!(
            "{}: {} already exist (--force replaces them, and every certificate made from the old CA stops working)",
            dir.display(),
            existing.join(", ")
        )));
    }
    let temp = |f: &OutFile| dir.join(format!(".{}.{}.tmp", f.name, std::process::id()));
    let mut written = Vec::new();
    let result = (|| -> Result<(), Failure> {
        for f in files {
            let t = temp(f);
            write_file(&t, &f.text, f.secret).map_err(|e| io("write", &t, e))?;
            written.push(t);
        }
        for f in files {
            let (t, p) = (temp(f), dir.join(&f.name));
            std::fs::rename(&t, &p).map_err(|e| io("rename into place", &p, e))?;
        }
        Ok(())
    })();
    if result.is_err() {
        for t in &written {
            let _ = std::fs::remove_file(t);
        }
    }
    result
}

fn write_file(path: &Path, text: &str, secret: bool) -> std::io::Result<()> {
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(if secret { 0o600 } else { 0o644 })
        .open(path)?;
    f.write_all(text.as_bytes())?;
    f.sync_all()
}

/// `puzzle certs`: makes and writes the set; prints what went where.
pub fn cmd_certs(o: &CertsOptions, out: &mut dyn Write) -> Result<i32, Failure> {
    let roster = roster(o)?;
    let files = make(&roster).map_err(|e| Failure::failed(format!("certificates: {e}")))?;
    write_all(&o.out, &files, o.force)?;
    let names: Vec<&str> = files.iter().map(|f| f.name.as_str()).collect();
    let _ = writeln!(
        out,
        "wrote {} files to {}: {}\nca.key stays with whoever makes certificates; every host gets ca.pem, {ROSTER_FILE} and the key and certificate of the roles it runs.",
        files.len(),
        o.out.display(),
        names.join(" ")
    );
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robot_lists_parse() {
        assert_eq!(parse_robots("1-4").unwrap(), vec![1, 2, 3, 4]);
        assert_eq!(parse_robots("1-2, 7").unwrap(), vec![1, 2, 7]);
        for bad in ["", " , ", "4-1", "x", "1,1", "1-3,2", "0-20000"] {
            assert!(parse_robots(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn hosts_parse_with_robot_ids_as_agents() {
        let (label, roles) = parse_host("base=world,coordinator,1,2").unwrap();
        assert_eq!(label, "base");
        assert_eq!(roles, ["world", "coordinator", "agent-1", "agent-2"]);
        assert!(parse_host("base").is_err());
    }

    #[test]
    fn a_set_is_written_whole_or_not_at_all() {
        let dir = tempfile::tempdir().unwrap();
        let o = CertsOptions {
            out: dir.path().join("certs"),
            robots: "1-2".into(),
            hosts: vec!["base=world,coordinator,1".into()],
            force: false,
        };
        assert_eq!(cmd_certs(&o, &mut Vec::new()).unwrap(), 0);
        let mut names: Vec<String> = std::fs::read_dir(&o.out)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        for want in [
            "ca.pem",
            "ca.key",
            "world.pem",
            "coordinator.key",
            "agent-2.pem",
            "bridge-base.key",
            "observer.pem",
            "swarm.toml",
        ] {
            assert!(names.iter().any(|n| n == want), "{want}: {names:?}");
        }
        assert!(!names.iter().any(|n| n.ends_with(".tmp")), "{names:?}");
        let ca = std::fs::read_to_string(o.out.join("ca.pem")).unwrap();
        // Again without --force: refused, and nothing changed.
        let e = cmd_certs(&o, &mut Vec::new()).unwrap_err();
        assert_eq!(e.code, 2);
        assert!(e.message.contains("already exist"), "{}", e.message);
        assert_eq!(std::fs::read_to_string(o.out.join("ca.pem")).unwrap(), ca);
        let forced = CertsOptions {
            force: true,
            ..o.clone()
        };
        assert_eq!(cmd_certs(&forced, &mut Vec::new()).unwrap(), 0);
        assert_ne!(std::fs::read_to_string(o.out.join("ca.pem")).unwrap(), ca);
        let roster = Roster::load(&o.out.join(ROSTER_FILE)).unwrap();
        assert_eq!(roster.robots, vec![1, 2]);
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(o.out.join("agent-1.key"))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o077, 0, "a private key readable by others");
    }

    #[test]
    fn bad_input_is_refused_before_anything_is_written() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("certs");
        for (robots, hosts) in [
            ("", vec![]),
            ("1-2", vec!["base=world,3"]),
            ("1", vec!["a b=1"]),
        ] {
            let o = CertsOptions {
                out: out.clone(),
                robots: robots.into(),
                hosts: hosts.into_iter().map(String::from).collect(),
                force: false,
            };
            assert_eq!(
                cmd_certs(&o, &mut Vec::new()).unwrap_err().code,
                2,
                "{robots} {:?}",
                o.hosts
            );
        }
        assert!(!out.exists());
        // A file where the directory should be.
        std::fs::write(&out, "").unwrap();
        let o = CertsOptions {
            out: out.join("sub"),
            robots: "1".into(),
            hosts: vec![],
            force: false,
        };
        assert_eq!(cmd_certs(&o, &mut Vec::new()).unwrap_err().code, 2);
    }
}
