//! The HTTP side: axum routes over the watched runs, the embedded page
//! and its assets, and one server-sent-event stream that pushes each
//! run's new journal lines.

use crate::run::{Content, RunDir};
use crate::{surrogate, views, DashboardError, Result};
use axum::extract::{Path as UrlPath, Query, State};
use axum::http::{header, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use futures_util::stream::{self, Stream};
use serde_json::{json, Value};
use std::collections::{HashMap, VecDeque};
use std::convert::Infallible;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How often the run directories are looked at: a new journal line is on
/// the page within this, the page's own throttle and a round trip.
pub const POLL: Duration = Duration::from_millis(150);

/// A surrogate is refitted at most this often per (run, method), however
/// many pages ask: the fit is the one costly thing the dashboard does. An
/// ask for the observations of the last fit is answered from the cache.
pub const REFIT_EVERY: Duration = Duration::from_secs(15);

/// Most new episodes one event carries; the page fetches the rest.
const EVENT_MAX: usize = 50;

const INDEX: &str = include_str!("../assets/index.html");
const APP_JS: &str = include_str!("../assets/dashboard.js");
const APP_CSS: &str = include_str!("../assets/dashboard.css");
const UPLOT_JS: &str = include_str!("../assets/uplot/uPlot.iife.min.js");
const UPLOT_CSS: &str = include_str!("../assets/uplot/uPlot.min.css");
const UPLOT_LICENSE: &str = include_str!("../assets/uplot/LICENSE");

type Cache = Mutex<HashMap<(String, String), (u64, Instant, Arc<String>)>>;

/// What a surrogate was fitted on.
#[derive(Clone, Copy, PartialEq, Eq)]
struct FitInput {
    epoch: u64,
    points: usize,
    returns: usize,
}

/// A surrogate fitted for a (run, method).
struct Fit {
    input: FitInput,
    at: Instant,
    body: Arc<String>,
}

struct App {
    runs: Vec<Arc<RunDir>>,
    changed: tokio::sync::watch::Sender<u64>,
    views: Cache,
    fits: Mutex<HashMap<(String, String), Fit>>,
    // One fit at a time; waited for here, not on the blocking pool, so
    // pages asking for a fit never hold the threads other views need.
    fitting: tokio::sync::Mutex<()>,
}

impl App {
    fn run(&self, name: &str) -> Option<Arc<RunDir>> {
        self.runs.iter().find(|r| r.name == name).cloned()
    }
}

/// A bound dashboard, not yet serving.
pub struct Server {
    listener: std::net::TcpListener,
    app: Arc<App>,
    stop: Arc<AtomicBool>,
}

impl Server {
    /// Reads the run directories and binds `addr` (port 0: any free one).
    pub fn bind(dirs: &[PathBuf], addr: SocketAddr) -> Result<Self> {
        let dirs = crate::run::expand(dirs)?;
        if dirs.is_empty() {
            return Err(DashboardError::NoRuns);
        }
        let names = crate::run::names(&dirs);
        let runs = names
            .into_iter()
            .zip(dirs)
            .map(|(n, d)| RunDir::open(n, d))
            .collect();
        let listener =
            std::net::TcpListener::bind(addr).map_err(|source| DashboardError::Bind {
                addr: addr.to_string(),
                hint: bind_hint(source.kind()),
                source,
            })?;
        listener
            .set_nonblocking(true)
            .map_err(DashboardError::Serve)?;
        Ok(Self {
            listener,
            app: Arc::new(App {
                runs,
                changed: tokio::sync::watch::channel(0).0,
                views: Mutex::new(HashMap::new()),
                fits: Mutex::new(HashMap::new()),
                fitting: tokio::sync::Mutex::new(()),
            }),
            stop: Arc::new(AtomicBool::new(false)),
        })
    }

    /// The address it listens on.
    pub fn addr(&self) -> Result<SocketAddr> {
        self.listener.local_addr().map_err(DashboardError::Serve)
    }

    /// The runs it shows: name, directory and state, as `/api/runs` has them.
    pub fn runs(&self) -> Vec<Value> {
        self.app.runs.iter().map(|r| views::run_entry(r)).collect()
    }

    /// Serves until the process ends, on a single-threaded runtime (the
    /// dashboard shares the machine with the run it watches).
    pub fn run(self) -> Result<()> {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .max_blocking_threads(4)
            .build()
            .map_err(DashboardError::Serve)?;
        let watcher = {
            let (app, stop) = (self.app.clone(), self.stop.clone());
            std::thread::Builder::new()
                .name("dashboard-watch".into())
                .spawn(move || watch(&app, &stop))
                .map_err(DashboardError::Serve)?
        };
        let r = rt.block_on(async move {
            let listener =
                tokio::net::TcpListener::from_std(self.listener).map_err(DashboardError::Serve)?;
            axum::serve(listener, router(self.app.clone()))
                .await
                .map_err(DashboardError::Serve)
        });
        self.stop.store(true, Ordering::Relaxed);
        let _ = watcher.join();
        r
    }
}

/// What to do when the address cannot be bound, for the usual causes.
fn bind_hint(kind: std::io::ErrorKind) -> &'static str {
    use std::io::ErrorKind;
    match kind {
        ErrorKind::AddrInUse => {
            " (another program, perhaps another hetbo dashboard, holds that port: give another --port, or --port 0 for any free one)"
        }
        ErrorKind::AddrNotAvailable => {
            " (no interface of this machine has that address: --listen takes one of its own addresses, or 0.0.0.0 for all)"
        }
        ErrorKind::PermissionDenied => " (ports below 1024 need privileges: give --port 1024 or above)",
        _ => "",
    }
}

/// Looks at every run directory each [`POLL`] and tells the event streams
/// what changed.
fn watch(app: &App, stop: &AtomicBool) {
    while !stop.load(Ordering::Relaxed) {
        let mut any = false;
        for r in &app.runs {
            any |= r.refresh();
        }
        if any {
            app.changed.send_modify(|v| *v += 1);
        }
        std::thread::sleep(POLL);
    }
}

fn router(app: Arc<App>) -> Router {
    Router::new()
        .route("/", get(|| async { asset("text/html; charset=utf-8", INDEX) }))
        .route(
            "/assets/dashboard.js",
            get(|| async { asset("text/javascript; charset=utf-8", APP_JS) }),
        )
        .route(
            "/assets/dashboard.css",
            get(|| async { asset("text/css; charset=utf-8", APP_CSS) }),
        )
        .route(
            "/assets/uPlot.iife.min.js",
            get(|| async { asset("text/javascript; charset=utf-8", UPLOT_JS) }),
        )
        .route(
            "/assets/uPlot.min.css",
            get(|| async { asset("text/css; charset=utf-8", UPLOT_CSS) }),
        )
        .route(
            "/assets/uPlot-LICENSE.txt",
            get(|| async { asset("text/plain; charset=utf-8", UPLOT_LICENSE) }),
        )
        .route("/api/runs", get(api_runs))
        .route("/api/runs/{name}", get(api_overview))
        .route("/api/runs/{name}/points", get(api_points))
        .route("/api/runs/{name}/points/since", get(api_points_since))
        .route("/api/runs/{name}/episodes", get(api_episodes))
        .route("/api/runs/{name}/surrogate", get(api_surrogate))
        .route("/api/compare", get(api_compare))
        .route("/api/events", get(api_events))
        .fallback(|| async {
            json_error(
                StatusCode::NOT_FOUND,
                "no such page: the dashboard serves /, /api/runs, /api/runs/NAME[/points|/points/since|/episodes|/surrogate], /api/compare and /api/events".into(),
            )
        })
        .with_state(app)
}

fn asset(kind: &'static str, body: &'static str) -> Response {
    ([(header::CONTENT_TYPE, kind)], body).into_response()
}

fn json_body(s: Arc<String>) -> Response {
    (
        [
            (header::CONTENT_TYPE, "application/json"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        s.as_str().to_owned(),
    )
        .into_response()
}

fn json_error(code: StatusCode, msg: String) -> Response {
    (
        code,
        [(header::CONTENT_TYPE, "application/json")],
        json!({ "error": msg }).to_string(),
    )
        .into_response()
}

fn no_run(name: &str, app: &App) -> Response {
    let names: Vec<&str> = app.runs.iter().map(|r| r.name.as_str()).collect();
    json_error(
        StatusCode::NOT_FOUND,
        format!("no run `{name}` here; the runs are: {}", names.join(", ")),
    )
}

/// A view of one run, computed once per version of the run on the
/// blocking pool and shared by every page that asks.
async fn cached(
    app: Arc<App>,
    r: Arc<RunDir>,
    kind: &'static str,
    f: fn(&RunDir) -> Value,
) -> Response {
    let key = (r.name.clone(), kind.to_string());
    let v = r.version();
    if let Ok(c) = app.views.lock() {
        if let Some((cv, _, s)) = c.get(&key) {
            if *cv == v {
                return json_body(s.clone());
            }
        }
    }
    let r2 = r.clone();
    let body = tokio::task::spawn_blocking(move || f(&r2).to_string()).await;
    match body {
        Ok(s) => {
            let s = Arc::new(s);
            if let Ok(mut c) = app.views.lock() {
                c.insert(key, (v, Instant::now(), s.clone()));
            }
            json_body(s)
        }
        Err(e) => json_error(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("building the {kind} of `{}`: {e}", r.name),
        ),
    }
}

async fn api_runs(State(app): State<Arc<App>>) -> Response {
    let v: Vec<Value> = app.runs.iter().map(|r| views::run_entry(r)).collect();
    json_body(Arc::new(Value::Array(v).to_string()))
}

async fn api_overview(State(app): State<Arc<App>>, UrlPath(name): UrlPath<String>) -> Response {
    match app.run(&name) {
        Some(r) => cached(app, r, "overview", views::overview).await,
        None => no_run(&name, &app),
    }
}

async fn api_points(State(app): State<Arc<App>>, UrlPath(name): UrlPath<String>) -> Response {
    match app.run(&name) {
        Some(r) => cached(app, r, "points", views::points).await,
        None => no_run(&name, &app),
    }
}

#[derive(serde::Deserialize)]
struct SinceQuery {
    episodes: Option<usize>,
    epoch: Option<u64>,
}

/// The points a page lacks (see [`views::points_since`]): built per ask,
/// from the run in memory; only the touched points are serialised.
async fn api_points_since(
    State(app): State<Arc<App>>,
    UrlPath(name): UrlPath<String>,
    Query(q): Query<SinceQuery>,
) -> Response {
    let Some(r) = app.run(&name) else {
        return no_run(&name, &app);
    };
    let body = tokio::task::spawn_blocking(move || {
        views::points_since(&r, q.episodes.unwrap_or(0), q.epoch).to_string()
    })
    .await;
    match body {
        Ok(s) => json_body(Arc::new(s)),
        Err(e) => json_error(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("the new points of `{name}`: {e}"),
        ),
    }
}

#[derive(serde::Deserialize)]
struct FromQuery {
    from: Option<usize>,
}

async fn api_episodes(
    State(app): State<Arc<App>>,
    UrlPath(name): UrlPath<String>,
    Query(q): Query<FromQuery>,
) -> Response {
    let Some(r) = app.run(&name) else {
        return no_run(&name, &app);
    };
    let c = r.content();
    let v = match &*c {
        Content::Run(d) => json!({
            "episodes": d.episodes.len(),
            "epoch": r.epoch(),
            "lines": views::recent(d, q.from.unwrap_or(0), 1000),
        }),
        _ => json!({"episodes": 0, "epoch": r.epoch(), "lines": []}),
    };
    json_body(Arc::new(v.to_string()))
}

#[derive(serde::Deserialize)]
struct MethodQuery {
    method: Option<String>,
}

async fn api_surrogate(
    State(app): State<Arc<App>>,
    UrlPath(name): UrlPath<String>,
    Query(q): Query<MethodQuery>,
) -> Response {
    let Some(r) = app.run(&name) else {
        return no_run(&name, &app);
    };
    let method = q.method.unwrap_or_else(|| "all".into());
    let (spec, obs, n) = {
        let c = r.content();
        let Content::Run(d) = &*c else {
            return json_error(
                StatusCode::CONFLICT,
                format!("`{name}` is not a run yet: nothing to fit"),
            );
        };
        if method != "all" && !d.spec.methods.contains(&method) {
            return json_error(
                StatusCode::NOT_FOUND,
                format!(
                    "run `{name}` has no method `{method}`; its methods are: {} (or all)",
                    d.spec.methods.join(", ")
                ),
            );
        }
        let mut obs = hetbo_report::results::observations(&d.spec, &d.episodes);
        if method != "all" {
            obs.retain(|o| o.method == method);
        }
        (d.spec.clone(), obs, d.episodes.len() as u64)
    };
    // The fit's input, exactly: the journal only grows within an epoch, so
    // the same points with the same replicates are the same observations.
    let input = FitInput {
        epoch: r.epoch(),
        points: obs.len(),
        returns: obs.iter().map(|o| o.returns.len()).sum(),
    };
    let key = (name.clone(), method.clone());
    let fresh = |app: &App| {
        let c = app.fits.lock().ok()?;
        let f = c.get(&key)?;
        if f.input == input {
            Some((f.body.clone(), "same-input"))
        } else if f.at.elapsed() < REFIT_EVERY {
            Some((f.body.clone(), "rate-limited"))
        } else {
            None
        }
    };
    if let Some((s, why)) = fresh(&app) {
        return fit_body(s, why);
    }
    let _one = app.fitting.lock().await;
    // Another page's request may have fitted it meanwhile.
    if let Some((s, why)) = fresh(&app) {
        return fit_body(s, why);
    }
    let m2 = method.clone();
    let body = tokio::task::spawn_blocking(move || {
        let t0 = Instant::now();
        let mut v = surrogate::surrogate(&spec, &m2, &obs);
        v["episodes"] = json!(n);
        v["points"] = json!(input.points);
        v["fit_ms"] = json!(t0.elapsed().as_secs_f64() * 1e3);
        v.to_string()
    })
    .await;
    match body {
        Ok(s) => {
            let s = Arc::new(s);
            if let Ok(mut c) = app.fits.lock() {
                c.insert(
                    key,
                    Fit {
                        input,
                        at: Instant::now(),
                        body: s.clone(),
                    },
                );
            }
            fit_body(s, "fitted")
        }
        Err(e) => json_error(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("fitting the surrogate of `{name}` ({method}): {e}"),
        ),
    }
}

/// A surrogate answer, saying in `x-hetbo-fit` whether it was fitted for
/// this ask, is the cached fit of the same observations (`same-input`), or
/// the last fit of fewer observations, younger than [`REFIT_EVERY`]
/// (`rate-limited`).
fn fit_body(s: Arc<String>, how: &'static str) -> Response {
    let mut r = json_body(s);
    r.headers_mut()
        .insert("x-hetbo-fit", header::HeaderValue::from_static(how));
    r
}

#[derive(serde::Deserialize)]
struct RunsQuery {
    runs: Option<String>,
}

async fn api_compare(State(app): State<Arc<App>>, Query(q): Query<RunsQuery>) -> Response {
    let picked: Vec<Arc<RunDir>> = match &q.runs {
        None => app.runs.clone(),
        Some(list) => {
            let mut v = Vec::new();
            for n in list.split(',').filter(|n| !n.is_empty()) {
                match app.run(n) {
                    Some(r) => v.push(r),
                    None => return no_run(n, &app),
                }
            }
            v
        }
    };
    let body = tokio::task::spawn_blocking(move || {
        let refs: Vec<&RunDir> = picked.iter().map(|r| r.as_ref()).collect();
        views::compare(&refs).to_string()
    })
    .await;
    match body {
        Ok(s) => json_body(Arc::new(s)),
        Err(e) => json_error(StatusCode::INTERNAL_SERVER_ERROR, format!("compare: {e}")),
    }
}

struct Events {
    app: Arc<App>,
    rx: tokio::sync::watch::Receiver<u64>,
    seen: Vec<(u64, usize)>,
    queue: VecDeque<Event>,
}

impl Events {
    /// Queues one event per run whose version moved since the last look.
    fn look(&mut self) {
        for (i, r) in self.app.runs.iter().enumerate() {
            let v = r.version();
            if self.seen[i].0 == v && self.seen[i].1 != usize::MAX {
                continue;
            }
            let c = r.content();
            let n = views::episodes(&c);
            let from = if self.seen[i].1 == usize::MAX {
                n
            } else {
                self.seen[i].1.min(n)
            };
            let lines = match &*c {
                Content::Run(d) => views::recent(d, from, EVENT_MAX),
                _ => Vec::new(),
            };
            let data = json!({
                "name": r.name,
                "version": v,
                "epoch": r.epoch(),
                "state": views::state(&c),
                "episodes": n,
                "lines": lines,
            });
            drop(c);
            self.seen[i] = (v, n);
            self.queue
                .push_back(Event::default().event("run").data(data.to_string()));
        }
    }
}

/// `/api/events`: one `run` event per change of a run (state, episode
/// count and its new episodes, at most 50), the first for every run at once.
async fn api_events(
    State(app): State<Arc<App>>,
) -> Sse<impl Stream<Item = std::result::Result<Event, Infallible>>> {
    let mut ev = Events {
        rx: app.changed.subscribe(),
        seen: vec![(0, usize::MAX); app.runs.len()],
        queue: VecDeque::new(),
        app,
    };
    ev.look();
    let s = stream::unfold(ev, |mut ev| async move {
        loop {
            if let Some(e) = ev.queue.pop_front() {
                return Some((Ok(e), ev));
            }
            // The sender lives as long as the server.
            if ev.rx.changed().await.is_err() {
                return None;
            }
            ev.look();
        }
    });
    Sse::new(s).keep_alive(KeepAlive::new().interval(Duration::from_secs(15)))
}
