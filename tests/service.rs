//! The render service over real HTTP: the server on 127.0.0.1:0, a real client.

use std::time::{Duration, Instant};

use gnrad::service::{self, Config};
use reqwest::header::{HeaderValue, CONTENT_TYPE};
use reqwest::{Client, StatusCode};
use serde_json::Value;
use tokio::sync::oneshot;

struct Server {
    base: String,
    client: Client,
    stop: Option<oneshot::Sender<()>>,
    done: Option<tokio::task::JoinHandle<anyhow::Result<()>>>,
}

impl Server {
    async fn start(config: Config) -> Server {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let base = format!("http://{}", listener.local_addr().unwrap());
        let (stop, stopped) = oneshot::channel::<()>();
        let done = tokio::spawn(service::serve(listener, config, async {
            let _ = stopped.await;
        }));
        Server { base, client: Client::new(), stop: Some(stop), done: Some(done) }
    }

    fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    async fn submit(&self, script: &str) -> reqwest::Response {
        self.client
            .post(self.url("/v1/jobs"))
            .header(CONTENT_TYPE, "text/plain")
            .body(script.to_string())
            .send()
            .await
            .unwrap()
    }

    async fn submit_ok(&self, script: &str) -> String {
        let r = self.submit(script).await;
        assert_eq!(r.status(), StatusCode::ACCEPTED);
        let job: Value = r.json_value().await;
        job["id"].as_str().unwrap().to_string()
    }

    async fn job(&self, id: &str) -> Value {
        self.client.get(self.url(&format!("/v1/jobs/{id}"))).send().await.unwrap().json_value().await
    }

    /// Polls until the job is in a final state.
    async fn wait(&self, id: &str, timeout: Duration) -> Value {
        let start = Instant::now();
        loop {
            let job = self.job(id).await;
            let status = job["status"].as_str().unwrap_or("");
            if ["succeeded", "failed", "canceled"].contains(&status) {
                return job;
            }
            assert!(start.elapsed() < timeout, "job {id} still {status} after {timeout:?}");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    async fn wait_status(&self, id: &str, want: &str, timeout: Duration) -> Value {
        let start = Instant::now();
        loop {
            let job = self.job(id).await;
            if job["status"] == want {
                return job;
            }
            assert!(start.elapsed() < timeout, "job {id} not {want} after {timeout:?}: {job}");
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    async fn stop(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(done) = self.done.take() {
            tokio::time::timeout(Duration::from_secs(20), done).await.expect("server stops promptly").unwrap().unwrap();
        }
    }
}

trait JsonValue {
    async fn json_value(self) -> Value;
}

impl JsonValue for reqwest::Response {
    async fn json_value(self) -> Value {
        let bytes = self.bytes().await.unwrap();
        serde_json::from_slice(&bytes).unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&bytes)))
    }
}

fn scene(name: &str) -> String {
    std::fs::read_to_string(format!("scenes/{name}")).unwrap()
}

/// A scene that runs until it is cancelled (a fine mesh, a tiny threshold).
fn long_scene() -> String {
    scene("cornell.gn").replace("set walls 16", "set walls 40").replace("threshold 0.01", "threshold 0.000001")
}

/// Two workers and a store of its own (a fresh data directory) per server.
fn config() -> Config {
    let data_dir = std::env::temp_dir().join(format!("gnrad-service-test-{}", uuid::Uuid::new_v4()));
    Config { workers: 2, data_dir, ..Config::default() }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cornell_job_runs_to_success_with_frames_and_images() {
    let server = Server::start(config()).await;
    // The Cornell box, smaller and asking for intermediate frames, so the test is quick.
    let script =
        scene("cornell.gn").replace("set walls 16", "set walls 6").replace("shadows 4", "shadows 4 iteration 50");
    let r = server.submit(&script).await;
    assert_eq!(r.status(), StatusCode::ACCEPTED);
    let location = r.headers()["location"].to_str().unwrap().to_string();
    let job: Value = r.json_value().await;
    assert_eq!(location, format!("/v1/jobs/{}", job["id"].as_str().unwrap()));
    assert_eq!(job["status"], "queued");
    let id = job["id"].as_str().unwrap();
    let done = server.wait(id, Duration::from_secs(120)).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["attempts"], 1);
    assert_eq!(done["progress"]["fraction"], 1.0);
    assert!(done["progress"]["unshot_fraction"].as_f64().unwrap() <= 0.01);
    for key in ["created_at", "started_at", "finished_at"] {
        assert!(done[key].as_str().unwrap().ends_with('Z'), "{key}");
    }

    // The final image, both formats, at the camera's size (512 x 512), the same pixels.
    let png = server.client.get(server.url(done["links"]["image_png"].as_str().unwrap())).send().await.unwrap();
    assert_eq!(png.headers()[CONTENT_TYPE], "image/png");
    let png = gnrad::render::decode_png(&png.bytes().await.unwrap()).unwrap();
    assert_eq!((png.width, png.height), (512, 512));
    let ppm = server.client.get(server.url(done["links"]["image_ppm"].as_str().unwrap())).send().await.unwrap();
    let ppm = gnrad::render::read_ppm(&ppm.bytes().await.unwrap()).unwrap();
    assert_eq!((ppm.width, ppm.height), (512, 512));
    assert_eq!(ppm.pixels, png.pixels);
    assert!(png.pixels.iter().flatten().any(|v| *v > 0), "the image is not black");

    // Intermediate frames every 50 shots, each fetchable.
    let frames = done["frames"].as_array().unwrap();
    assert!(frames.len() >= 2, "{done}");
    assert_eq!(frames[0]["shot"], 50);
    assert_eq!(frames[1]["shot"], 100);
    for f in frames.iter().take(2) {
        let r = server.client.get(server.url(f["png"].as_str().unwrap())).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::OK);
        let img = gnrad::render::decode_png(&r.bytes().await.unwrap()).unwrap();
        assert_eq!((img.width, img.height), (512, 512));
        let r = server.client.get(server.url(f["ppm"].as_str().unwrap())).send().await.unwrap();
        assert_eq!(gnrad::render::read_ppm(&r.bytes().await.unwrap()).unwrap().width, 512);
    }
    let latest = server.client.get(server.url(&format!("/v1/jobs/{id}/frames/latest.png"))).send().await.unwrap();
    assert_eq!(latest.status(), StatusCode::OK);
    assert_eq!(latest.headers()["x-gnrad-shot"], frames.last().unwrap()["shot"].to_string().as_str());

    // The solution, in the export schema.
    let patches: Value =
        server.client.get(server.url(&format!("/v1/jobs/{id}/patches.json"))).send().await.unwrap().json_value().await;
    assert_eq!(patches["surfaces"][0]["name"], "floor");
    assert_eq!(patches["surfaces"][0]["patches"].as_array().unwrap().len(), 36);
    assert_eq!(patches["stats"]["shots"], done["progress"]["shots"]);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_gets_the_right_problem() {
    let server = Server::start(Config { max_body: 4096, ..config() }).await;

    // A script error: 422 with the line and column.
    let r = server.submit("gn_material m radiosity reflect 0.5 0.5 0.5\ngn_model f recsurface {{0 0 0} {0 0 1} {1 0 0}} material nope\n").await;
    assert_eq!(r.status(), StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(r.headers()[CONTENT_TYPE], "application/problem+json");
    let p: Value = r.json_value().await;
    assert_eq!(p["code"], "script_invalid");
    assert_eq!(p["status"], 422);
    let errors = p["errors"].as_array().unwrap();
    assert!(
        errors.iter().any(|e| e["line"] == 2
            && e["column"] == 58
            && e["message"].as_str().unwrap().contains("undefined material `nope`")),
        "{p}"
    );

    // A scene over the patch limit: 422 naming the limit.
    let huge = scene("twopatch.gn").replace("subdivide 9 9", "subdivide 100000 100000");
    let p: Value = server.submit(&huge).await.json_value().await;
    assert_eq!((p["status"].as_u64(), p["code"].as_str()), (Some(422), Some("scene_too_large")));
    assert_eq!(p["limit"]["name"], "max_patches");
    assert_eq!(p["limit"]["value"], 200_000);

    // Not UTF-8: 422 at the byte.
    let r = server
        .client
        .post(server.url("/v1/jobs"))
        .header(CONTENT_TYPE, "text/plain")
        .body(b"set a 1\nset \xff 2\n".to_vec())
        .send()
        .await
        .unwrap();
    let p: Value = r.json_value().await;
    assert_eq!((p["errors"][0]["line"].as_u64(), p["errors"][0]["column"].as_u64()), (Some(2), Some(5)));

    // Over the body limit: 413.
    let r = server.submit(&"#".repeat(5000)).await;
    assert_eq!(r.status(), StatusCode::PAYLOAD_TOO_LARGE);
    assert_eq!(r.json_value().await["code"], "body_too_large");

    // Wrong media type: 415.
    let r = server
        .client
        .post(server.url("/v1/jobs"))
        .header(CONTENT_TYPE, "application/json")
        .body("{}")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::UNSUPPORTED_MEDIA_TYPE);
    let r = server.client.post(server.url("/v1/jobs")).body("x").send().await.unwrap();
    assert_eq!(r.status(), StatusCode::UNSUPPORTED_MEDIA_TYPE);

    // Unknown job: 404, for a well-formed id and for garbage.
    for id in ["00000000-0000-4000-8000-000000000000", "not-a-job"] {
        let r = server.client.get(server.url(&format!("/v1/jobs/{id}"))).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::NOT_FOUND);
        assert_eq!(r.json_value().await["code"], "job_not_found");
    }
    let r = server.client.get(server.url("/v1/nothing")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::NOT_FOUND);

    // Bad list parameters: 400.
    let r = server.client.get(server.url("/v1/jobs?status=done")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::BAD_REQUEST);
    let r = server.client.get(server.url("/v1/jobs?limit=0")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::BAD_REQUEST);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_queue_says_when_to_retry_and_cancel_frees_the_worker() {
    let server = Server::start(Config { workers: 1, queue_limit: 1, ..config() }).await;
    let long = server.submit_ok(&long_scene()).await;
    server.wait_status(&long, "running", Duration::from_secs(30)).await;
    let waiting = server.submit_ok(&scene("twopatch.gn")).await;

    // The image of an unfinished job: 409.
    let r = server.client.get(server.url(&format!("/v1/jobs/{long}/image.png"))).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::CONFLICT);
    assert_eq!(r.json_value().await["code"], "job_not_finished");

    // One running, one queued, queue limit 1: the next is refused with Retry-After.
    let r = server.submit(&scene("twopatch.gn")).await;
    assert_eq!(r.status(), StatusCode::TOO_MANY_REQUESTS);
    assert!(r.headers()["retry-after"].to_str().unwrap().parse::<u64>().unwrap() >= 1);
    assert_eq!(r.json_value().await["code"], "queue_full");

    // A queued job can be cancelled at once.
    let extra_queue = server.client.post(server.url(&format!("/v1/jobs/{waiting}/cancel"))).send().await.unwrap();
    assert_eq!(extra_queue.status(), StatusCode::OK);
    assert_eq!(extra_queue.json_value().await["status"], "canceled");
    let next = server.submit_ok(&scene("twopatch.gn")).await;

    // Cancel the running job: it stops within a shot, and the worker takes the next job.
    let asked = Instant::now();
    let r = server.client.post(server.url(&format!("/v1/jobs/{long}/cancel"))).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.json_value().await["cancel_requested"], true);
    let canceled = server.wait(&long, Duration::from_secs(10)).await;
    assert_eq!(canceled["status"], "canceled");
    assert!(asked.elapsed() < Duration::from_secs(5), "cancel took {:?}", asked.elapsed());
    // Cancel is idempotent.
    let again = server.client.post(server.url(&format!("/v1/jobs/{long}/cancel"))).send().await.unwrap();
    assert_eq!(again.status(), StatusCode::OK);
    assert_eq!(server.wait(&next, Duration::from_secs(30)).await["status"], "succeeded");
    // Cancelling a finished job is a conflict; deleting it removes it.
    let r = server.client.post(server.url(&format!("/v1/jobs/{next}/cancel"))).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::CONFLICT);
    let r = server.client.delete(server.url(&format!("/v1/jobs/{next}"))).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::NO_CONTENT);
    let r = server.client.get(server.url(&format!("/v1/jobs/{next}/image.png"))).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::NOT_FOUND);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn token_guards_v1_and_cors_answers_only_the_allowed_origin() {
    let allowed = "https://farm.example";
    let server = Server::start(Config {
        token: Some("s3cret".into()),
        cors_origin: Some(HeaderValue::from_static(allowed)),
        ..config()
    })
    .await;
    let r = server.client.get(server.url("/v1/jobs")).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    assert_eq!(r.headers()[CONTENT_TYPE], "application/problem+json");
    assert_eq!(r.json_value().await["code"], "unauthorized");
    let r = server.client.get(server.url("/v1/jobs")).bearer_auth("wrong").send().await.unwrap();
    assert_eq!(r.status(), StatusCode::UNAUTHORIZED);
    let r = server.client.get(server.url("/v1/jobs")).bearer_auth("s3cret").send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    // Health and metrics stay open for probes.
    assert_eq!(server.client.get(server.url("/healthz")).send().await.unwrap().status(), StatusCode::OK);

    let preflight = |origin: &'static str| {
        server
            .client
            .request(reqwest::Method::OPTIONS, server.url("/v1/jobs"))
            .header("Origin", origin)
            .header("Access-Control-Request-Method", "POST")
            .header("Access-Control-Request-Headers", "authorization, content-type")
            .send()
    };
    let ok = preflight(allowed).await.unwrap();
    assert!(ok.status().is_success());
    assert_eq!(ok.headers()["access-control-allow-origin"], allowed);
    let methods = ok.headers()["access-control-allow-methods"].to_str().unwrap().to_ascii_uppercase();
    assert!(methods.contains("POST"), "{methods}");
    let other = preflight("https://evil.example").await.unwrap();
    assert!(other.headers().get("access-control-allow-origin").is_none());
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn etag_polls_get_304_until_the_job_changes() {
    let server = Server::start(Config { workers: 1, ..config() }).await;
    let long = server.submit_ok(&long_scene()).await;
    let queued = server.submit_ok(&scene("twopatch.gn")).await;
    let r = server.client.get(server.url(&format!("/v1/jobs/{queued}"))).send().await.unwrap();
    let tag = r.headers()["etag"].clone();
    let r = server
        .client
        .get(server.url(&format!("/v1/jobs/{queued}")))
        .header("If-None-Match", tag.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::NOT_MODIFIED);
    server.client.post(server.url(&format!("/v1/jobs/{long}/cancel"))).send().await.unwrap();
    server.wait(&queued, Duration::from_secs(30)).await;
    let r =
        server.client.get(server.url(&format!("/v1/jobs/{queued}"))).header("If-None-Match", tag).send().await.unwrap();
    assert_eq!(r.status(), StatusCode::OK);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_event_stream_delivers_progress_and_then_the_final_status() {
    let server = Server::start(config()).await;
    let script =
        scene("cornell.gn").replace("set walls 16", "set walls 5").replace("shadows 4", "shadows 4 iteration 100");
    let id = server.submit_ok(&script).await;
    let mut r = server.client.get(server.url(&format!("/v1/jobs/{id}/events"))).send().await.unwrap();
    assert_eq!(r.headers()[CONTENT_TYPE], "text/event-stream");
    let mut text = String::new();
    // The stream ends by itself after the final status.
    let read = tokio::time::timeout(Duration::from_secs(120), async {
        while let Some(chunk) = r.chunk().await.unwrap() {
            text.push_str(&String::from_utf8_lossy(&chunk));
        }
    });
    read.await.expect("the stream ends after the final status");
    let events: Vec<(&str, Value)> = text
        .split("\n\n")
        .filter_map(|block| {
            let name = block.lines().find_map(|l| l.strip_prefix("event: "))?;
            let data = block.lines().find_map(|l| l.strip_prefix("data: "))?;
            Some((name, serde_json::from_str(data).unwrap()))
        })
        .collect();
    assert_eq!(events.first().unwrap().0, "status");
    let (last_name, last) = events.last().unwrap();
    assert_eq!((*last_name, last["status"].as_str()), ("status", Some("succeeded")));
    let progress: Vec<&Value> = events.iter().filter(|(n, _)| *n == "progress").map(|(_, v)| v).collect();
    assert!(!progress.is_empty(), "{text}");
    assert!(progress.windows(2).all(|w| w[0]["shots"].as_u64() < w[1]["shots"].as_u64()));
    assert!(events.iter().any(|(n, v)| *n == "frame" && v["shot"] == 100), "{text}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn many_concurrent_jobs_and_pollers_all_finish_once() {
    let server = std::sync::Arc::new(Server::start(config()).await);
    let script = scene("twopatch.gn").replace("subdivide 9 9", "subdivide 5 5");
    let submits = (0..24).map(|_| {
        let s = server.clone();
        let script = script.clone();
        tokio::spawn(async move { s.submit_ok(&script).await })
    });
    let mut ids = Vec::new();
    for s in submits {
        ids.push(s.await.unwrap());
    }
    let pollers = ids.iter().cloned().map(|id| {
        let s = server.clone();
        tokio::spawn(async move { s.wait(&id, Duration::from_secs(120)).await })
    });
    for p in pollers {
        let job = p.await.unwrap();
        assert_eq!(job["status"], "succeeded");
        assert_eq!(job["attempts"], 1, "run once: {job}");
    }
    // Listing: newest first, paged by cursor, filtered by status.
    let page: Value =
        server.client.get(server.url("/v1/jobs?limit=10&status=succeeded")).send().await.unwrap().json_value().await;
    let jobs = page["jobs"].as_array().unwrap();
    assert_eq!(jobs.len(), 10);
    assert_eq!(jobs[0]["id"], ids[23].as_str());
    let cursor = page["next_cursor"].as_str().unwrap();
    let page2: Value = server
        .client
        .get(server.url(&format!("/v1/jobs?limit=20&cursor={cursor}")))
        .send()
        .await
        .unwrap()
        .json_value()
        .await;
    assert_eq!(page2["jobs"].as_array().unwrap().len(), 14);
    assert_eq!(page2["jobs"][0]["id"], ids[13].as_str());
    assert!(page2["next_cursor"].is_null());
    let metrics = server.client.get(server.url("/metrics")).send().await.unwrap().text().await.unwrap();
    assert!(metrics.contains("gnrad_jobs_finished_total{status=\"succeeded\"} 24\n"), "{metrics}");
    assert!(metrics.contains("gnrad_solve_seconds_count 24\n"));
    if let Ok(server) = std::sync::Arc::try_unwrap(server) {
        server.stop().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_ends_event_streams_and_stops_running_solves() {
    let server = Server::start(Config { workers: 1, ..config() }).await;
    let long = server.submit_ok(&long_scene()).await;
    server.wait_status(&long, "running", Duration::from_secs(30)).await;
    let mut events = server.client.get(server.url(&format!("/v1/jobs/{long}/events"))).send().await.unwrap();
    let first = events.chunk().await.unwrap().unwrap();
    assert!(String::from_utf8_lossy(&first).contains("event: status"));
    let asked = Instant::now();
    server.stop().await; // returns only when the server and its workers have stopped
    assert!(asked.elapsed() < Duration::from_secs(10));
    // The stream ended (the connection closed) rather than hanging.
    let rest = tokio::time::timeout(Duration::from_secs(5), async { while let Ok(Some(_)) = events.chunk().await {} });
    rest.await.expect("the event stream ends on shutdown");
}

#[test]
fn the_openapi_document_describes_exactly_the_routes() {
    let spec: serde_yaml::Value = serde_yaml::from_str(service::OPENAPI_YAML).unwrap();
    let mut documented = Vec::new();
    for (path, item) in spec["paths"].as_mapping().unwrap() {
        for (method, _) in item.as_mapping().unwrap() {
            let method = method.as_str().unwrap();
            if method != "parameters" {
                documented.push((method.to_ascii_uppercase(), path.as_str().unwrap().to_string()));
            }
        }
    }
    let mut routed: Vec<(String, String)> =
        service::api::ROUTES.iter().map(|(m, p)| (m.to_string(), p.to_string())).collect();
    documented.sort();
    routed.sort();
    assert_eq!(documented, routed);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_documented_route_is_served() {
    let server = Server::start(config()).await;
    for (method, path) in service::api::ROUTES {
        let path = path
            .replace("{id}", "00000000-0000-4000-8000-000000000000")
            .replace("{frame}", "latest.png")
            .replace("{file}", "app.js")
            .replace("{name}", "cornell");
        let method = reqwest::Method::from_bytes(method.as_bytes()).unwrap();
        let r = server
            .client
            .request(method.clone(), server.url(&path))
            .header(CONTENT_TYPE, "text/plain")
            .body("")
            .send()
            .await
            .unwrap();
        assert_ne!(r.status(), StatusCode::METHOD_NOT_ALLOWED, "{method} {path}");
        if r.status() == StatusCode::NOT_FOUND {
            // The fallback says `not_found`; a routed handler says the job is unknown.
            assert_eq!(r.json_value().await["code"], "job_not_found", "{method} {path} is not routed");
        }
    }
    server.stop().await;
}
