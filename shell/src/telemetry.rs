//! Logs and traces. Logs go to stderr, filtered by `RUST_LOG`. Traces are
//! off unless the standard `OTEL_EXPORTER_OTLP_ENDPOINT` (or
//! `OTEL_EXPORTER_OTLP_TRACES_ENDPOINT`) is set: then the spans of target
//! [`SPANS`] are exported over OTLP, by the protocol
//! `OTEL_EXPORTER_OTLP_PROTOCOL` names (`grpc`, `http/protobuf` — the
//! standard's default — or `http/json`; `https://` over gRPC only, with the
//! Mozilla roots and `OTEL_EXPORTER_OTLP_CERTIFICATE`'s CA), as the service
//! `OTEL_SERVICE_NAME` names (else the program's name). The SDK honours
//! the other standard variables (`OTEL_EXPORTER_OTLP_HEADERS`,
//! `OTEL_TRACES_SAMPLER`, `OTEL_BSP_SCHEDULE_DELAY`, …);
//! `OTEL_SDK_DISABLED=true` or `OTEL_TRACES_EXPORTER=none` turn traces off.
//!
//! The spans are never seen by the log's layer, and with traces off no
//! layer wants them: a span of [`SPANS`] then costs a check of its
//! call site's cached interest, nothing more.

use opentelemetry::propagation::TextMapPropagator;
use opentelemetry::trace::TracerProvider as _;
use opentelemetry_sdk::propagation::TraceContextPropagator;
use opentelemetry_sdk::trace::SdkTracerProvider;
use std::collections::HashMap;
use tracing_opentelemetry::OpenTelemetrySpanExt;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{Layer, filter};

/// The target of every span that is exported: `tracing::info_span!(target:
/// shell::SPANS, …)`.
pub const SPANS: &str = "evoctf::span";

static TRACES: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether this process exports traces: work done only for a span (a
/// route's name copied, the runs walked for a close's span) is skipped
/// when it does not.
pub fn traces_on() -> bool {
    TRACES.load(std::sync::atomic::Ordering::Relaxed)
}

/// Why traces could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum TelemetryError {
    #[error(
        "OTEL_EXPORTER_OTLP_PROTOCOL={0:?}: the protocols are grpc, http/protobuf and http/json"
    )]
    Protocol(String),
    #[error(
        "{0}: http/protobuf and http/json export here over plain HTTP only; for an https:// endpoint use OTEL_EXPORTER_OTLP_PROTOCOL=grpc (TLS with the Mozilla roots, and OTEL_EXPORTER_OTLP_CERTIFICATE's CA if set)"
    )]
    HttpsOverHttp(String),
    #[error("OTEL_EXPORTER_OTLP_CERTIFICATE={0:?}: {1}")]
    Certificate(String, std::io::Error),
    #[error("the OTLP trace exporter: {0}")]
    Exporter(#[from] opentelemetry_otlp::ExporterBuildError),
    #[error("the log filter: {0}")]
    Filter(String),
}

/// What [`init`] set up: flush it with [`Telemetry::shutdown`] before the
/// process ends, or the last spans are lost.
#[derive(Debug)]
pub struct Telemetry {
    provider: Option<SdkTracerProvider>,
}

impl Telemetry {
    /// Whether spans are exported.
    pub fn traces(&self) -> bool {
        self.provider.is_some()
    }

    /// Exports what is buffered and stops the exporter. It waits on the
    /// exporter's thread, whose requests run on the async runtime: it is
    /// called from that runtime, and waits on a blocking thread.
    pub async fn shutdown(self) {
        if let Some(provider) = self.provider {
            let flushed = tokio::task::spawn_blocking(move || provider.shutdown()).await;
            if let Ok(Err(e)) = flushed {
                tracing::warn!(error = %e, "the trace exporter did not flush");
            }
        }
    }
}

/// The value of environment variable `name`, if set and not empty.
fn var(name: &str) -> Option<String> {
    std::env::var(name).ok().filter(|v| !v.trim().is_empty())
}

/// Whether the environment asks for traces.
fn traces_wanted() -> bool {
    let endpoint =
        var("OTEL_EXPORTER_OTLP_TRACES_ENDPOINT").or_else(|| var("OTEL_EXPORTER_OTLP_ENDPOINT"));
    let disabled = var("OTEL_SDK_DISABLED").is_some_and(|v| v.eq_ignore_ascii_case("true"));
    let none = var("OTEL_TRACES_EXPORTER").is_some_and(|v| v.eq_ignore_ascii_case("none"));
    endpoint.is_some() && !disabled && !none
}

/// Sets up the log (stderr: colours on a terminal, plain text for files
/// and collectors; `RUST_LOG`, else `default_filter`) and, if the
/// environment asks for them, traces as `service` (module docs). With
/// traces on it is called within a tokio runtime, which the exporter's
/// requests run on.
pub fn init(default_filter: &str, service: &str) -> Result<Telemetry, TelemetryError> {
    let filter = match var("RUST_LOG") {
        Some(f) => tracing_subscriber::EnvFilter::try_new(&f)
            .map_err(|e| TelemetryError::Filter(format!("RUST_LOG={f:?}: {e}")))?,
        None => tracing_subscriber::EnvFilter::new(default_filter),
    };
    let log = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_filter(filter::FilterExt::and(
            filter,
            filter::filter_fn(|m| m.target() != SPANS),
        ));
    let provider = if traces_wanted() {
        Some(provider(service)?)
    } else {
        None
    };
    let traces = provider.as_ref().map(|p| {
        tracing_opentelemetry::layer()
            .with_tracer(p.tracer("evoctf"))
            .with_location(false)
            .with_threads(false)
            .with_filter(filter::Targets::new().with_target(SPANS, tracing::Level::TRACE))
    });
    tracing_subscriber::registry().with(log).with(traces).init();
    if provider.is_some() {
        TRACES.store(true, std::sync::atomic::Ordering::Relaxed);
        tracing::info!("traces are exported over OTLP");
    }
    Ok(Telemetry { provider })
}

/// How spans travel to the endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Transport {
    Grpc,
    HttpProtobuf,
    HttpJson,
}

/// The transport `protocol` (`OTEL_EXPORTER_OTLP_PROTOCOL`) names for
/// `endpoint`.
fn transport(protocol: &str, endpoint: &str) -> Result<Transport, TelemetryError> {
    let transport = match protocol.trim().to_ascii_lowercase().as_str() {
        "grpc" => Transport::Grpc,
        "http/protobuf" => Transport::HttpProtobuf,
        "http/json" => Transport::HttpJson,
        _ => return Err(TelemetryError::Protocol(protocol.to_string())),
    };
    if transport != Transport::Grpc
        && endpoint
            .trim_start()
            .to_ascii_lowercase()
            .starts_with("https:")
    {
        return Err(TelemetryError::HttpsOverHttp(endpoint.to_string()));
    }
    Ok(transport)
}

/// TLS for a gRPC endpoint that is `https://` (or has no scheme, which the
/// exporter reads as `https://` unless `OTEL_EXPORTER_OTLP_INSECURE` is
/// true): the Mozilla roots the build carries (webpki), and the CA of
/// `OTEL_EXPORTER_OTLP_CERTIFICATE` if it names one.
fn grpc_tls(
    endpoint: &str,
) -> Result<Option<opentelemetry_otlp::tonic_types::transport::ClientTlsConfig>, TelemetryError> {
    use opentelemetry_otlp::tonic_types::transport::{Certificate, ClientTlsConfig};
    let lower = endpoint.trim().to_ascii_lowercase();
    let insecure = var("OTEL_EXPORTER_OTLP_TRACES_INSECURE")
        .or_else(|| var("OTEL_EXPORTER_OTLP_INSECURE"))
        .is_some_and(|v| v.eq_ignore_ascii_case("true"));
    let tls = lower.starts_with("https://") || (!lower.contains("://") && !insecure);
    if !tls {
        return Ok(None);
    }
    let mut config = ClientTlsConfig::new().with_enabled_roots();
    if let Some(path) = var("OTEL_EXPORTER_OTLP_TRACES_CERTIFICATE")
        .or_else(|| var("OTEL_EXPORTER_OTLP_CERTIFICATE"))
    {
        let pem = std::fs::read(&path).map_err(|e| TelemetryError::Certificate(path.clone(), e))?;
        config = config.ca_certificate(Certificate::from_pem(pem));
    }
    Ok(Some(config))
}

fn provider(service: &str) -> Result<SdkTracerProvider, TelemetryError> {
    use opentelemetry_otlp::{Protocol, WithExportConfig, WithHttpConfig};
    let protocol = var("OTEL_EXPORTER_OTLP_TRACES_PROTOCOL")
        .or_else(|| var("OTEL_EXPORTER_OTLP_PROTOCOL"))
        .unwrap_or_else(|| "http/protobuf".into());
    let endpoint = var("OTEL_EXPORTER_OTLP_TRACES_ENDPOINT")
        .or_else(|| var("OTEL_EXPORTER_OTLP_ENDPOINT"))
        .unwrap_or_default();
    let exporter = match transport(&protocol, &endpoint)? {
        Transport::Grpc => {
            use opentelemetry_otlp::WithTonicConfig;
            let mut builder = opentelemetry_otlp::SpanExporter::builder().with_tonic();
            if let Some(tls) = grpc_tls(&endpoint)? {
                builder = builder.with_tls_config(tls);
            }
            builder.build()?
        }
        http => opentelemetry_otlp::SpanExporter::builder()
            .with_http()
            .with_protocol(if http == Transport::HttpJson {
                Protocol::HttpJson
            } else {
                Protocol::HttpBinary
            })
            .with_http_client(RuntimeHttp::new())
            .build()?,
    };
    let named = var("OTEL_SERVICE_NAME").is_some()
        || var("OTEL_RESOURCE_ATTRIBUTES").is_some_and(|a| a.contains("service.name="));
    let mut resource = opentelemetry_sdk::Resource::builder();
    if !named {
        resource = resource.with_service_name(service.to_string());
    }
    Ok(SdkTracerProvider::builder()
        .with_batch_exporter(exporter)
        .with_resource(resource.build())
        .build())
}

/// An HTTP client for the OTLP/HTTP exporter: hyper's, its requests run on
/// the tokio runtime it was made in (the exporter's own thread has none).
#[derive(Debug, Clone)]
struct RuntimeHttp {
    runtime: tokio::runtime::Handle,
    client: hyper_util::client::legacy::Client<
        hyper_util::client::legacy::connect::HttpConnector,
        http_body_util::Full<bytes::Bytes>,
    >,
}

impl RuntimeHttp {
    fn new() -> RuntimeHttp {
        RuntimeHttp {
            runtime: tokio::runtime::Handle::current(),
            client: hyper_util::client::legacy::Client::builder(
                hyper_util::rt::TokioExecutor::new(),
            )
            .build_http(),
        }
    }
}

/// The most bytes of a collector's answer read (it says only how many
/// spans it took).
const MAX_ANSWER: usize = 1 << 20;

#[async_trait::async_trait]
impl opentelemetry_http::HttpClient for RuntimeHttp {
    async fn send_bytes(
        &self,
        request: http::Request<bytes::Bytes>,
    ) -> Result<http::Response<bytes::Bytes>, opentelemetry_http::HttpError> {
        use http_body_util::BodyExt;
        let client = self.client.clone();
        let (parts, body) = request.into_parts();
        let request = http::Request::from_parts(parts, http_body_util::Full::new(body));
        let answer = self.runtime.spawn(async move {
            let response =
                tokio::time::timeout(std::time::Duration::from_secs(10), client.request(request))
                    .await
                    .map_err(|_| "the collector did not answer within 10 s")??;
            let (parts, body) = response.into_parts();
            let body = http_body_util::Limited::new(body, MAX_ANSWER)
                .collect()
                .await?
                .to_bytes();
            Ok::<_, opentelemetry_http::HttpError>(http::Response::from_parts(parts, body))
        });
        answer.await?
    }
}

/// The W3C `traceparent` of `span`, to carry its context to another
/// process; empty if it is not exported.
pub fn traceparent(span: &tracing::Span) -> String {
    use opentelemetry::trace::TraceContextExt;
    if span.is_disabled() {
        return String::new();
    }
    traceparent_of(span.context().span().span_context())
}

/// What `TraceContextPropagator` writes for `context`, without its map.
fn traceparent_of(context: &opentelemetry::trace::SpanContext) -> String {
    if !context.is_valid() {
        return String::new();
    }
    format!(
        "00-{}-{}-{:02x}",
        context.trace_id(),
        context.span_id(),
        context.trace_flags().to_u8() & opentelemetry::trace::TraceFlags::SAMPLED.to_u8()
    )
}

/// Makes `span` a child of the remote span of `traceparent` (from
/// [`traceparent`]); an empty or malformed one leaves it a root.
pub fn set_remote_parent(span: &tracing::Span, traceparent: &str) {
    if traceparent.is_empty() || span.is_disabled() {
        return;
    }
    let carrier = HashMap::from([("traceparent".to_string(), traceparent.to_string())]);
    let cx = TraceContextPropagator::new().extract(&carrier);
    let _ = span.set_parent(cx);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_protocols_are_the_standards_three_and_https_goes_over_grpc() {
        let http = "http://collector:4318";
        assert_eq!(transport("grpc", http).unwrap(), Transport::Grpc);
        assert_eq!(
            transport("HTTP/protobuf", http).unwrap(),
            Transport::HttpProtobuf
        );
        assert_eq!(transport("http/json", http).unwrap(), Transport::HttpJson);
        let e = transport("thrift", http).unwrap_err().to_string();
        assert!(e.contains("\"thrift\"") && e.contains("grpc"), "{e}");
        assert_eq!(
            transport("grpc", "https://collector:4317").unwrap(),
            Transport::Grpc
        );
        let e = transport("http/protobuf", "https://collector:4318")
            .unwrap_err()
            .to_string();
        assert!(e.contains("OTEL_EXPORTER_OTLP_PROTOCOL=grpc"), "{e}");
    }

    #[test]
    fn a_context_read_back_from_its_traceparent_is_the_same() {
        use opentelemetry::trace::TraceContextExt;
        let value = "00-0af7651916cd43dd8448eb211c80319c-b7ad6b7169203331-01";
        let carrier = HashMap::from([("traceparent".to_string(), value.to_string())]);
        let cx = TraceContextPropagator::new().extract(&carrier);
        let mut out: HashMap<String, String> = HashMap::new();
        TraceContextPropagator::new().inject_context(&cx, &mut out);
        assert_eq!(out["traceparent"], value);
        assert!(cx.span().span_context().is_remote());
        // Written without the propagator, the same.
        assert_eq!(traceparent_of(cx.span().span_context()), value);
        let unsampled = "00-0af7651916cd43dd8448eb211c80319c-b7ad6b7169203331-00";
        let carrier = HashMap::from([("traceparent".to_string(), unsampled.to_string())]);
        let cx = TraceContextPropagator::new().extract(&carrier);
        assert_eq!(traceparent_of(cx.span().span_context()), unsampled);
        // A span that is not exported has no context to carry.
        assert_eq!(traceparent(&tracing::Span::none()), "");
    }
}
