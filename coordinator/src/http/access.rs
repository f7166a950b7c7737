//! Who may read (docs/RELIABILITY.md, "Who may read"). Changes always need
//! the operator ([`super::Authorized`]); reads are open on loopback, and
//! private when the REST API is served beyond it (unless `--public-reads`):
//! then every route but `/healthz`, the login page and the dashboard's
//! script answers only the operator's token, a reader's read-only token,
//! or a dashboard session opened with one of them (the login page sets its
//! cookie); `/metrics` also answers the scrape token.
//!
//! The check is one layer over the whole router, so a route added later is
//! private without a line of its own (`coordinator/tests/api.rs` walks the
//! OpenAPI document and the pages to hold that).

use super::AppState;
use crate::error::ApiError;
use crate::service::credentials::{new_token, token_hash};
use axum::extract::{Request, State};
use axum::http::{HeaderMap, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Redirect, Response};
use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Whether reads need a token.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reads {
    /// Anyone who reaches the port reads (loopback, or `--public-reads`).
    Public,
    /// Reads need the operator's token, a reader's, or a session.
    Private,
}

/// Who a request comes from, as its bearer token or session cookie says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Who {
    /// The operator's token: reads and changes.
    Operator,
    /// A reader's read-only token (by the reader's name): reads only.
    Reader(String),
    /// The scrape token: `/metrics` only.
    Scraper,
    /// No token, or one that is no one's.
    Anyone,
}

/// The session cookie's name.
pub const COOKIE: &str = "evoctf_session";

/// How long a dashboard session lasts.
pub const SESSION: Duration = Duration::from_secs(12 * 3600);

/// Sessions held at most: past it, the oldest is forgotten (its browser
/// logs in again).
const MAX_SESSIONS: usize = 4096;

/// The dashboard's sessions, in memory (a restart logs every browser out),
/// by the SHA-256 of their cookie.
#[derive(Debug, Default)]
pub struct Logins {
    sessions: Mutex<HashMap<[u8; 32], Session>>,
}

#[derive(Debug, Clone)]
struct Session {
    who: Who,
    /// A reader's session: the hash of the token it was opened with (a
    /// reader revoked and issued again under its name opens no old
    /// session).
    token: Option<[u8; 32]>,
    opened: Instant,
}

impl Logins {
    /// Opens a session for `who`: returns its cookie's value.
    fn open(&self, who: Who, token: Option<[u8; 32]>, now: Instant) -> Result<String, ApiError> {
        let value = new_token()?;
        let mut sessions = self.lock();
        sessions.retain(|_, s| now.duration_since(s.opened) < SESSION);
        if sessions.len() >= MAX_SESSIONS
            && let Some(oldest) = sessions
                .iter()
                .min_by_key(|(_, s)| s.opened)
                .map(|(k, _)| *k)
        {
            sessions.remove(&oldest);
        }
        sessions.insert(
            token_hash(&value),
            Session {
                who,
                token,
                opened: now,
            },
        );
        Ok(value)
    }

    /// Who the session of cookie `value` is, and the hash of the token it
    /// was opened with if a reader's, if it is open.
    fn who(&self, value: &str, now: Instant) -> Option<(Who, Option<[u8; 32]>)> {
        let key = token_hash(value);
        let mut sessions = self.lock();
        let session = sessions.get(&key)?;
        if now.duration_since(session.opened) >= SESSION {
            sessions.remove(&key);
            return None;
        }
        Some((session.who.clone(), session.token))
    }

    /// Closes the session of cookie `value`.
    fn close(&self, value: &str) {
        self.lock().remove(&token_hash(value));
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<[u8; 32], Session>> {
        self.sessions.lock().expect(
            "a lock is never held across a panic: a panic stops the process (shell::stop_on_panic)",
        )
    }
}

impl AppState {
    /// Who a token is.
    fn who_has(&self, token: &str) -> Who {
        if self
            .token
            .as_deref()
            .is_some_and(|t| crate::token::same(token, t))
        {
            Who::Operator
        } else if let Some(name) = self.coordinator.credentials().reader_of_token(token) {
            Who::Reader(name)
        } else if self
            .scrape_token
            .as_deref()
            .is_some_and(|t| crate::token::same(token, t))
        {
            Who::Scraper
        } else {
            Who::Anyone
        }
    }

    /// Who sent a request with these headers: its bearer token's, else its
    /// session's (a reader's session ends with the reader).
    pub fn who(&self, headers: &HeaderMap) -> Who {
        let bearer = headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "));
        if let Some(token) = bearer {
            return self.who_has(token);
        }
        match session_cookie(headers).and_then(|v| self.logins.who(&v, Instant::now())) {
            Some((Who::Reader(name), token)) => {
                // Its token still the reader's: not revoked meanwhile.
                let current = token.and_then(|t| self.coordinator.credentials().reader_of_hash(&t));
                if current.as_deref() == Some(name.as_str()) {
                    Who::Reader(name)
                } else {
                    Who::Anyone
                }
            }
            Some((who, _)) => who,
            None => Who::Anyone,
        }
    }

    /// Whether a request with these headers may read now (a stream that
    /// outlives a revocation asks again at every event).
    pub fn may_read(&self, headers: &HeaderMap) -> bool {
        self.reads == Reads::Public || matches!(self.who(headers), Who::Operator | Who::Reader(_))
    }
}

/// The session cookie's value, if the request carries one.
fn session_cookie(headers: &HeaderMap) -> Option<String> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(cookie::Cookie::split_parse)
        .filter_map(Result::ok)
        .find(|c| c.name() == COOKIE)
        .map(|c| c.value().to_string())
}

/// Paths anyone may read, private reads or not.
fn open_path(path: &str) -> bool {
    matches!(
        path,
        "/healthz" | "/login" | "/logout" | "/static/dashboard.js"
    )
}

/// Whether `path` is one of the dashboard's pages (answered in HTML), not
/// of the API.
fn is_page(path: &str) -> bool {
    !(path.starts_with("/api/") || path == "/metrics")
}

/// The layer over every route: who the request is goes into its
/// extensions (for [`super::Authorized`]); with private reads, a request
/// of no one's is refused (a page with the login form, the API with its
/// JSON error), and a scrape token reads `/metrics` only.
pub async fn guard(State(s): State<AppState>, mut request: Request, next: Next) -> Response {
    let who = s.who(request.headers());
    let path = request.uri().path();
    if s.reads == Reads::Private && !open_path(path) {
        let allowed = match &who {
            Who::Operator | Who::Reader(_) => true,
            Who::Scraper => path == "/metrics" && request.method() == Method::GET,
            Who::Anyone => false,
        };
        if !allowed {
            if who == Who::Scraper {
                return ApiError::Forbidden("the scrape token reads GET /metrics only".into())
                    .into_response();
            }
            if is_page(path) {
                let next = request
                    .uri()
                    .path_and_query()
                    .map_or("/", |p| p.as_str())
                    .to_string();
                return login_page(StatusCode::UNAUTHORIZED, &next, None);
            }
            let mut refused = ApiError::Unauthorized.into_response();
            refused.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                header::HeaderValue::from_static("Bearer"),
            );
            return refused;
        }
    }
    request.extensions_mut().insert(who);
    next.run(request).await
}

/// A path of this site to go to after logging in: `next` if it is one,
/// else the runs page (never another site: `//host` or `http://`).
fn local_path(next: &str) -> &str {
    // Visible ASCII only: a browser drops a tab or a line break from a
    // Location, which would make `/<tab>/host` another site's.
    if next.starts_with('/')
        && !next.starts_with("//")
        && !next.contains('\\')
        && next.bytes().all(|b| b.is_ascii_graphic())
    {
        next
    } else {
        "/"
    }
}

/// The login page: a form for a token (the operator's or a reader's),
/// which works without JavaScript.
fn login_page(status: StatusCode, next: &str, problem: Option<&str>) -> Response {
    (
        status,
        [(header::CACHE_CONTROL, "no-store")],
        Html(dashboard::pages::login_html(local_path(next), problem)),
    )
        .into_response()
}

/// `?next=` of the login page.
#[derive(Debug, serde::Deserialize)]
pub(super) struct LoginQuery {
    next: Option<String>,
}

/// `GET /login`: the form.
pub(super) async fn login_form(
    super::ApiQuery(q): super::ApiQuery<LoginQuery>,
) -> Result<Response, ApiError> {
    Ok(login_page(
        StatusCode::OK,
        q.next.as_deref().unwrap_or("/"),
        None,
    ))
}

/// What the login form sends.
#[derive(Debug, serde::Deserialize)]
pub(super) struct LoginForm {
    token: String,
    next: Option<String>,
}

/// `POST /login`: a form (`application/x-www-form-urlencoded`, from this
/// site's page only) or JSON with `token` (and `next`). The operator's or
/// a reader's token opens a session: its cookie (HttpOnly, SameSite=Strict;
/// Secure when the request came over HTTPS, as a TLS-terminating proxy's
/// `X-Forwarded-Proto` says) and a redirect to `next`.
pub(super) async fn login(
    State(s): State<AppState>,
    headers: HeaderMap,
    body: axum::body::Bytes,
) -> Result<Response, ApiError> {
    if let Some(why) = super::other_site(&headers) {
        return Err(ApiError::Invalid(why));
    }
    let kind = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    let essence = kind.split(';').next().unwrap_or("").trim();
    let form: LoginForm = if essence.eq_ignore_ascii_case("application/json") {
        serde_json::from_slice(&body).map_err(|e| ApiError::Invalid(format!("body: {e}")))?
    } else if essence.eq_ignore_ascii_case("application/x-www-form-urlencoded") {
        serde_urlencoded::from_bytes(&body).map_err(|e| ApiError::Invalid(format!("body: {e}")))?
    } else {
        return Err(ApiError::Invalid(format!(
            "Content-Type: the login takes a form or application/json, not {kind:?}"
        )));
    };
    let next = form.next.as_deref().unwrap_or("/");
    let who = s.who_has(form.token.trim());
    if !matches!(who, Who::Operator | Who::Reader(_)) {
        return Ok(login_page(
            StatusCode::UNAUTHORIZED,
            next,
            Some("That token is neither the operator's nor a reader's."),
        ));
    }
    // A session held before is closed: one a login, never one kept alive.
    if let Some(old) = session_cookie(&headers) {
        s.logins.close(&old);
    }
    let token = matches!(who, Who::Reader(_)).then(|| token_hash(form.token.trim()));
    let value = s.logins.open(who, token, Instant::now())?;
    let secure = headers
        .get("x-forwarded-proto")
        .and_then(|v| v.to_str().ok())
        .is_some_and(|p| p.eq_ignore_ascii_case("https"));
    let cookie = cookie::Cookie::build((COOKIE, value))
        .path("/")
        .http_only(true)
        .same_site(cookie::SameSite::Strict)
        .secure(secure)
        .max_age(cookie::time::Duration::seconds(SESSION.as_secs() as i64))
        .build();
    Ok((
        [(header::SET_COOKIE, cookie.to_string())],
        Redirect::to(local_path(next)),
    )
        .into_response())
}

/// `POST /logout`: closes the session and clears its cookie.
pub(super) async fn logout(State(s): State<AppState>, headers: HeaderMap) -> Response {
    if let Some(value) = session_cookie(&headers) {
        s.logins.close(&value);
    }
    let cleared = cookie::Cookie::build((COOKIE, ""))
        .path("/")
        .http_only(true)
        .same_site(cookie::SameSite::Strict)
        .max_age(cookie::time::Duration::ZERO)
        .build();
    (
        [(header::SET_COOKIE, cleared.to_string())],
        Redirect::to("/login"),
    )
        .into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_session_is_who_opened_it_until_it_ends_or_is_closed() {
        let logins = Logins::default();
        let t0 = Instant::now();
        let a = logins.open(Who::Operator, None, t0).unwrap();
        let b = logins
            .open(Who::Reader("lab".into()), Some([7; 32]), t0)
            .unwrap();
        assert_ne!(a, b);
        assert_eq!(logins.who(&a, t0), Some((Who::Operator, None)));
        assert_eq!(
            logins.who(&b, t0),
            Some((Who::Reader("lab".into()), Some([7; 32])))
        );
        assert_eq!(logins.who("not-a-session", t0), None);
        logins.close(&a);
        assert_eq!(logins.who(&a, t0), None);
        assert_eq!(logins.who(&b, t0 + SESSION), None, "it ended");
    }

    #[test]
    fn after_logging_in_a_browser_goes_to_this_site_only() {
        assert_eq!(local_path("/runs/1?x=2"), "/runs/1?x=2");
        for elsewhere in [
            "//evil.example/",
            "https://evil.example/",
            "evil",
            "/\\evil",
            "/\t/evil.example",
            "/\n/evil.example",
            "/ /evil.example",
        ] {
            assert_eq!(local_path(elsewhere), "/", "{elsewhere}");
        }
    }

    #[test]
    fn the_session_cookie_is_found_among_others() {
        let mut headers = HeaderMap::new();
        headers.insert(
            header::COOKIE,
            "a=1; evoctf_session=abc; b=2".parse().unwrap(),
        );
        assert_eq!(session_cookie(&headers), Some("abc".into()));
        headers.insert(header::COOKIE, "a=1".parse().unwrap());
        assert_eq!(session_cookie(&headers), None);
    }
}
