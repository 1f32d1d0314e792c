//! The daemon's web page in a real browser: headless Chromium (Debian's `chromium` and
//! `chromium-driver`) driven over WebDriver by fantoccini, against `gonio daemon` as a process
//! on the embedded simulator. Without the browser the test says so and passes — except under
//! `CI=true`, where it fails (`.ci/run` installs the browser).
//!
//! Screenshots go to `$GONIO_SCREENSHOTS` when set (`GONIO_SCREENSHOTS=docs/img cargo test
//! --test it web` makes the README's).

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::support::{gonio, run_ok};

/// A child process killed (and reaped) when dropped, whatever the test did.
struct Reaped(Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A loopback port nobody listens on now (the test's daemon takes it).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// One HTTP/1.1 GET on loopback, the path sent as given (no normalisation of `..`): status and
/// body (content-length or chunked).
pub fn get(port: u16, path: &str) -> (u16, Vec<u8>) {
    try_get(port, path, &[]).unwrap()
}

/// [`get`] with extra header lines, an I/O error returned.
pub fn try_get(port: u16, path: &str, headers: &[&str]) -> std::io::Result<(u16, Vec<u8>)> {
    let bad = |m: &str| std::io::Error::other(m.to_string());
    let mut s = TcpStream::connect(("127.0.0.1", port))?;
    s.set_read_timeout(Some(Duration::from_secs(20)))?;
    let extra: String = headers.iter().map(|h| format!("{h}\r\n")).collect();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n{extra}\r\n"
    )?;
    // Read to the end of the body: by its content-length (a server may keep the connection
    // open whatever was asked), else to the end of the stream.
    let mut all = Vec::new();
    let mut buf = [0u8; 65536];
    let (split, head) = loop {
        let n = s.read(&mut buf)?;
        if n == 0 {
            return Err(bad("closed before the headers ended"));
        }
        all.extend_from_slice(&buf[..n]);
        if let Some(p) = all.windows(4).position(|w| w == b"\r\n\r\n") {
            break (p, String::from_utf8_lossy(&all[..p]).to_lowercase());
        }
    };
    let length = head
        .lines()
        .find_map(|l| l.strip_prefix("content-length:"))
        .and_then(|v| v.trim().parse::<usize>().ok());
    match length {
        Some(len) => {
            while all.len() < split + 4 + len {
                let n = s.read(&mut buf)?;
                if n == 0 {
                    return Err(bad("body cut short"));
                }
                all.extend_from_slice(&buf[..n]);
            }
        }
        None => {
            s.read_to_end(&mut all)?;
        }
    }
    let mut body = all[split + 4..].to_vec();
    let status = head
        .get(9..12)
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| bad("no status"))?;
    if head.contains("transfer-encoding: chunked") {
        let mut out = Vec::new();
        let mut rest = &body[..];
        loop {
            let eol = rest
                .windows(2)
                .position(|w| w == b"\r\n")
                .ok_or_else(|| bad("chunk"))?;
            let n = usize::from_str_radix(String::from_utf8_lossy(&rest[..eol]).trim(), 16)
                .map_err(|_| bad("chunk size"))?;
            if n == 0 {
                break;
            }
            out.extend_from_slice(&rest[eol + 2..eol + 2 + n]);
            rest = &rest[eol + 4 + n..];
        }
        body = out;
    }
    Ok((status, body))
}

/// Waits until `GET path` answers 200.
pub fn wait_up(port: u16, path: &str, within: Duration) {
    let t = Instant::now();
    while t.elapsed() < within {
        if try_get(port, path, &[]).is_ok_and(|r| r.0 == 200) {
            return;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    panic!("no answer on port {port} within {within:?}");
}

/// Checks Prometheus text exposition: `# HELP`/`# TYPE` lines, then samples
/// `name{label="v",…} value` whose family was declared; returns the samples.
pub fn parse_prometheus(text: &str) -> Vec<(String, f64)> {
    let mut families = std::collections::BTreeMap::new();
    let mut samples = Vec::new();
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("# TYPE ") {
            let (name, kind) = rest.split_once(' ').expect("# TYPE name kind");
            assert!(
                ["counter", "gauge", "summary", "histogram", "untyped"].contains(&kind),
                "{line}"
            );
            families.insert(name.to_string(), kind.to_string());
            continue;
        }
        if line.starts_with("# HELP ") || line.is_empty() {
            continue;
        }
        let (series, value) = line.rsplit_once(' ').expect("sample line");
        let v: f64 = value.parse().unwrap_or_else(|_| panic!("value of {line}"));
        let name = series.split('{').next().unwrap();
        assert!(
            name.chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':'),
            "{line}"
        );
        if let Some(labels) = series.strip_prefix(name) {
            if !labels.is_empty() {
                assert!(labels.starts_with('{') && labels.ends_with('}'), "{line}");
                for kv in labels[1..labels.len() - 1].split(',') {
                    let (k, v) = kv.split_once('=').expect("label=value");
                    assert!(
                        !k.is_empty() && v.starts_with('"') && v.ends_with('"'),
                        "{line}"
                    );
                }
            }
        }
        let family = ["_sum", "_count", "_bucket"]
            .iter()
            .find_map(|s| name.strip_suffix(s).filter(|f| families.contains_key(*f)))
            .unwrap_or(name);
        assert!(families.contains_key(family), "{name} has no # TYPE");
        samples.push((series.to_string(), v));
    }
    samples
}

/// chromedriver, when the machine has it (else None, or a failure under CI=true).
fn chromedriver() -> Option<(Reaped, u16)> {
    let found = Command::new("chromedriver")
        .arg("--version")
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
        && ["chromium", "chromium-browser"].iter().any(|b| {
            Command::new(b)
                .arg("--version")
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success())
        });
    if !found {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true: chromium and chromium-driver must be installed (.ci/run installs them)"
        );
        eprintln!("skipped: no chromium/chromedriver (apt-get install chromium chromium-driver)");
        return None;
    }
    let port = free_port();
    let child = Command::new("chromedriver")
        .arg(format!("--port={port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let guard = Reaped(child);
    wait_up(port, "/status", Duration::from_secs(20));
    Some((guard, port))
}

fn config(dir: &Path, web_port: u16) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let plan = root.join("config/dry-run-plan.txt");
    let text = format!(
        r#"output = "runs"
timezone = "Europe/Paris"
[web]
listen = "127.0.0.1:{web_port}"
[instruments.fast]
port = "sim"
[instruments.fast.simulator]
speed = "instant"
[instruments.slow]
port = "sim"
[instruments.slow.simulator]
speed = "40"
[[campaign]]
name = "done"
instrument = "fast"
sample = "asphalt-7"
plan = "{plan}"
[campaign.completion]
grid = "5"
[[campaign]]
name = "live"
instrument = "slow"
sample = "asphalt-8"
plan = "{plan}"
schedule = "* * * * * *"
[campaign.completion]
grid = "5"
"#,
        plan = plan.display()
    );
    let p = dir.join("web.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn shot(name: &str, png: &[u8]) {
    if let Ok(dir) = std::env::var("GONIO_SCREENSHOTS") {
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(Path::new(&dir).join(name), png).unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_in_a_real_browser() {
    let Some((_driver, driver_port)) = chromedriver() else {
        return;
    };
    let started = Instant::now();
    let d = tempfile::tempdir().unwrap();
    let web_port = free_port();
    let cfg = config(d.path(), web_port);
    run_ok(&cfg, &["--campaign", "done"]);
    let done_dir = gonio::rundir::runs(&d.path().join("runs/done"))
        .pop()
        .unwrap();
    let done_id = done_dir.file_name().unwrap().to_string_lossy().into_owned();
    let log = std::fs::File::create(d.path().join("daemon.log")).unwrap();
    let _daemon = Reaped(
        gonio()
            .arg("daemon")
            .arg(&cfg)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap(),
    );
    wait_up(web_port, "/api/status", Duration::from_secs(30));

    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        serde_json::json!({"args": ["--headless=new", "--no-sandbox", "--disable-gpu",
            "--disable-dev-shm-usage", "--window-size=1200,1000"]}),
    );
    let browser =
        fantoccini::ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
            .capabilities(caps)
            .connect(&format!("http://127.0.0.1:{driver_port}"))
            .await
            .expect("a WebDriver session");
    let base = format!("http://127.0.0.1:{web_port}");

    // The dashboard: the live run's point count rises while the page stays loaded.
    browser.goto(&format!("{base}/")).await.unwrap();
    browser
        .execute("window.__loaded_once = 42; return null;", vec![])
        .await
        .unwrap();
    let points = |b: fantoccini::Client| async move {
        let v = b
            .execute(
                "const e = document.querySelector('.run[data-campaign=\"live\"] .points'); \
                 return e ? Number(e.textContent) : null;",
                vec![],
            )
            .await
            .unwrap();
        v.as_u64()
    };
    let t = Instant::now();
    let first = loop {
        if let Some(n) = points(browser.clone()).await.filter(|&n| n > 0) {
            break n;
        }
        assert!(t.elapsed() < Duration::from_secs(30), "no live run shown");
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    tokio::time::sleep(Duration::from_millis(2500)).await;
    let later = points(browser.clone()).await.expect("still shown");
    assert!(later > first, "points {first} → {later}: not updated live");
    let marker = browser
        .execute("return window.__loaded_once ?? null;", vec![])
        .await
        .unwrap();
    assert_eq!(marker, serde_json::json!(42), "the page was reloaded");
    shot("web-dashboard.png", &browser.screenshot().await.unwrap());

    // The run page: the r-table is there, every plot loads.
    browser
        .goto(&format!("{base}/runs/done/{done_id}"))
        .await
        .unwrap();
    let cells = browser
        .execute(
            "return document.querySelectorAll('#rtable td').length;",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(cells, serde_json::json!(29 * 20));
    let t = Instant::now();
    loop {
        let loaded = browser
            .execute(
                "const i = [...document.querySelectorAll('img.plot')]; \
                 return [i.length, i.filter(x => x.complete && x.naturalWidth > 0).length];",
                vec![],
            )
            .await
            .unwrap();
        let (n, ok) = (loaded[0].as_u64().unwrap(), loaded[1].as_u64().unwrap());
        assert!(n >= 5, "{n} plots on the page");
        if ok == n {
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "{ok} of {n} plots loaded"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    shot("web-run.png", &browser.screenshot().await.unwrap());

    // Every download link gives its file, byte for byte.
    let links = browser
        .execute(
            "return [...document.querySelectorAll('a.download')].map(a => a.getAttribute('href'));",
            vec![],
        )
        .await
        .unwrap();
    let links: Vec<String> = serde_json::from_value(links).unwrap();
    let on_disk = gonio::archive::entry::list_files(&done_dir);
    assert_eq!(links.len(), on_disk.len(), "{links:?}");
    for (href, file) in links.iter().zip(&on_disk) {
        let (status, body) = get(web_port, href);
        assert_eq!(status, 200, "{href}");
        assert!(
            body == std::fs::read(done_dir.join(file)).unwrap(),
            "{href} differs from {file}"
        );
    }
    // Nothing else: traversal, the lock, another run's id, files outside the archive.
    for bad in [
        format!("/runs/done/{done_id}/files/../../../web.toml"),
        format!("/runs/done/{done_id}/files/%2e%2e/%2e%2e/%2e%2e/web.toml"),
        format!("/runs/done/{done_id}/files/..%2f..%2f..%2fweb.toml"),
        format!("/runs/done/{done_id}/files//etc/passwd"),
        format!("/runs/done/{done_id}/files/run.lock"),
        format!("/runs/done/{done_id}/files/plots/../state.json"),
        "/runs/../../web.toml".to_string(),
        "/runs/done/nope/files/state.json".to_string(),
    ] {
        assert_eq!(get(web_port, &bad).0, 404, "{bad}");
    }
    let (status, _) = get(web_port, &format!("/runs/done/{done_id}/files/state.json"));
    assert_eq!(status, 200);

    // The sample's history page, for the README.
    browser
        .goto(&format!("{base}/runs?sample=asphalt-7"))
        .await
        .unwrap();
    browser
        .find(fantoccini::Locator::Css("svg.history"))
        .await
        .unwrap();
    shot("web-runs.png", &browser.screenshot().await.unwrap());

    // /metrics parses as Prometheus text and counts the completed run's points.
    let (status, body) = get(web_port, "/metrics");
    assert_eq!(status, 200);
    let samples = parse_prometheus(&String::from_utf8(body).unwrap());
    let state = gonio::rundir::read_state(&done_dir).unwrap();
    let measured = samples
        .iter()
        .find(|s| s.0 == "gonio_points_measured_total{campaign=\"done\"}")
        .unwrap();
    assert_eq!(measured.1, state.done as f64);
    assert!(samples
        .iter()
        .any(|s| s.0 == "gonio_running_runs" && s.1 >= 1.0));
    // /api/status: named fields, no positional arrays.
    let (_, body) = get(web_port, "/api/status");
    let s: serde_json::Value = serde_json::from_slice(&body).unwrap();
    for q in s["queue"].as_array().unwrap() {
        assert!(q["instrument"].is_string() && q["campaign"].is_string() && q["why"].is_string());
    }
    let live = &s["running"].as_array().unwrap()[0];
    assert_eq!(live["campaign"], "live");
    assert!(live["done"].as_u64().unwrap() >= later);
    browser.close().await.unwrap();
    eprintln!("browser test: {:.1} s", started.elapsed().as_secs_f64());
}

/// `[web]` is checked with the config: an address off loopback without a token, a bad
/// address, a short token — each refused (exit 2) naming its key.
#[test]
fn web_settings_are_checked_with_the_config() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("plan.txt"), "# plan\n10 180 10\n").unwrap();
    for (web, key, says) in [
        ("listen = \"0.0.0.0:8470\"", "web.listen", "set web.token"),
        (
            "listen = \"localhost\"",
            "web.listen",
            "not an address and port",
        ),
        ("token = \"short\"", "web.token", "at least 16 characters"),
        ("port = 1", "web", "unknown field"),
    ] {
        let p = d.path().join("c.toml");
        std::fs::write(
            &p,
            format!(
                "[web]\n{web}\n[instruments.sim]\nport = \"sim\"\n[[campaign]]\nname = \"a\"\n\
                 sample = \"s\"\nplan = \"plan.txt\"\nschedule = \"0 * * * *\"\n"
            ),
        )
        .unwrap();
        let out = gonio().arg("status").arg(&p).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{web}: {err}");
        assert!(err.contains(key) && err.contains(says), "{web}: {err}");
    }
}

/// With a token, every route answers 401 without it and 200 with it (header or query).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_token_guards_every_request() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("plan.txt"), "# plan\n10 180 10\n").unwrap();
    let p = d.path().join("c.toml");
    std::fs::write(
        &p,
        "[web]\nlisten = \"127.0.0.1:0\"\ntoken = \"0123456789abcdef\"\n[instruments.sim]\n\
         port = \"sim\"\n[[campaign]]\nname = \"a\"\nsample = \"s\"\nplan = \"plan.txt\"\n\
         schedule = \"0 * * * *\"\n",
    )
    .unwrap();
    let cfg = gonio::config::Config::load(&p).unwrap();
    let stop = tokio_util::sync::CancellationToken::new();
    let queue: gonio::web::QueueSource = std::sync::Arc::new(gonio::web::Queue::default);
    let (addr, task) = gonio::web::serve(cfg, queue, stop.clone()).await.unwrap();
    let port = addr.port();
    let codes = tokio::task::spawn_blocking(move || {
        let mut v = Vec::new();
        for path in [
            "/",
            "/api/status",
            "/runs",
            "/metrics",
            "/runs/a/x/files/state.json",
        ] {
            v.push((path, try_get(port, path, &[]).unwrap().0, 401));
            let with = format!(
                "{path}{}token=0123456789abcdef",
                if path.contains('?') { "&" } else { "?" }
            );
            let want = if path.contains("/files/") { 404 } else { 200 };
            v.push((path, try_get(port, &with, &[]).unwrap().0, want));
            let bearer = try_get(port, path, &["Authorization: Bearer 0123456789abcdef"])
                .unwrap()
                .0;
            v.push((path, bearer, want));
            let wrong = try_get(port, path, &["Authorization: Bearer 0123456789abcdeX"])
                .unwrap()
                .0;
            v.push((path, wrong, 401));
        }
        v
    })
    .await
    .unwrap();
    for (path, got, want) in codes {
        assert_eq!(got, want, "{path}");
    }
    stop.cancel();
    task.await.unwrap();
}
