//! The render service over real HTTP: the server on 127.0.0.1:0, a real client.

mod common;

use std::time::{Duration, Instant};

use axum::http::HeaderValue;
use common::*;
use gnrad::service::{self, Config};
use serde_json::Value;

/// Two workers and a store of its own (a fresh data directory) per server.
fn config() -> Config {
    Config { workers: 2, ..fresh_config("service-test") }
}

/// The Cornell box with `walls` patches a side, a frame every `every` shots: quick.
fn small_cornell(walls: u32, every: u32) -> String {
    let script = scene("cornell.gn").replace("set walls 16", &format!("set walls {walls}"));
    script.replace("shadows 4", &format!("shadows 4 iteration {every}"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cornell_job_runs_to_success_with_frames_and_images() {
    let server = Server::start(config()).await;
    let r = post_script(&server, &small_cornell(6, 50)).await;
    assert_eq!(r.status(), 202);
    let location = r.header("location").unwrap().to_string();
    let job: Value = r.json().await;
    assert_eq!(location, format!("/v1/jobs/{}", job["id"].as_str().unwrap()));
    assert_eq!(job["status"], "queued");
    let id = job["id"].as_str().unwrap();
    let done = wait_for(&server, id, Duration::from_secs(120), finished).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["attempts"], 1);
    assert_eq!(done["progress"]["fraction"], 1.0);
    assert!(done["progress"]["unshot_fraction"].as_f64().unwrap() <= 0.01);
    for key in ["created_at", "started_at", "finished_at"] {
        assert!(done[key].as_str().unwrap().ends_with('Z'), "{key}");
    }

    // The final image, both formats, at the camera's size (512 x 512), the same pixels.
    let png = server.get(done["links"]["image_png"].as_str().unwrap()).send().await.unwrap();
    assert_eq!(png.header("content-type"), Some("image/png"));
    let png = gnrad::render::decode_png(&png.bytes().await.unwrap()).unwrap();
    assert_eq!((png.width, png.height), (512, 512));
    let ppm = server.get(done["links"]["image_ppm"].as_str().unwrap()).send().await.unwrap();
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
        let r = server.get(f["png"].as_str().unwrap()).send().await.unwrap();
        assert_eq!(r.status(), 200);
        let img = gnrad::render::decode_png(&r.bytes().await.unwrap()).unwrap();
        assert_eq!((img.width, img.height), (512, 512));
        let r = server.get(f["ppm"].as_str().unwrap()).send().await.unwrap();
        assert_eq!(gnrad::render::read_ppm(&r.bytes().await.unwrap()).unwrap().width, 512);
    }
    let latest = server.get(&format!("/v1/jobs/{id}/frames/latest.png")).send().await.unwrap();
    assert_eq!(latest.status(), 200);
    assert_eq!(latest.header("x-gnrad-shot"), Some(frames.last().unwrap()["shot"].to_string().as_str()));

    // The solution, in the export schema.
    let patches: Value = server.get(&format!("/v1/jobs/{id}/patches.json")).send().await.unwrap().json().await;
    assert_eq!(patches["surfaces"][0]["name"], "floor");
    assert_eq!(patches["surfaces"][0]["patches"].as_array().unwrap().len(), 36);
    assert_eq!(patches["stats"]["shots"], done["progress"]["shots"]);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_finished_job_serves_its_mesh_overlay_as_a_png_the_size_of_its_image() {
    let server = Server::start(config()).await;
    let job: Value = post_script(&server, &small_cornell(6, 0)).await.json().await;
    let id = job["id"].as_str().unwrap();
    assert_eq!(job["links"]["mesh_png"], Value::Null, "no overlay before the job has succeeded");
    let done = wait_for(&server, id, Duration::from_secs(120), finished).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let link = done["links"]["mesh_png"].as_str().unwrap();
    assert_eq!(link, format!("/v1/jobs/{id}/mesh.png"));
    let r = server.get(link).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.header("content-type"), Some("image/png"));
    let overlay = gnrad::render::decode_png(&r.bytes().await.unwrap()).unwrap();
    let image = server.get(done["links"]["image_png"].as_str().unwrap()).send().await.unwrap();
    let image = gnrad::render::decode_png(&image.bytes().await.unwrap()).unwrap();
    assert_eq!((overlay.width, overlay.height), (image.width, image.height));
    // The lines change some pixels, not all.
    let changed = overlay.pixels.iter().zip(&image.pixels).filter(|(a, b)| a != b).count();
    println!("cornell (walls 6) mesh.png: {changed} of {} pixels on lines", overlay.pixels.len());
    assert!(changed > 1000 && changed < overlay.pixels.len() / 2, "{changed} pixels changed");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_gets_the_right_problem() {
    let server = Server::start(Config { max_body: 4096, ..config() }).await;

    // A script error: 422 with the line and column.
    let r = post_script(
        &server,
        "gn_material m radiosity reflect 0.5 0.5 0.5\ngn_model f recsurface {{0 0 0} {0 0 1} {1 0 0}} material nope\n",
    )
    .await;
    assert_eq!(r.status(), 422);
    assert_eq!(r.header("content-type"), Some("application/problem+json"));
    let p: Value = r.json().await;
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
    let p: Value = post_script(&server, &huge).await.json().await;
    assert_eq!((p["status"].as_u64(), p["code"].as_str()), (Some(422), Some("scene_too_large")));
    assert_eq!(p["limit"]["name"], "max_patches");
    assert_eq!(p["limit"]["value"], 200_000);

    // A budget over the element limit: 422 naming it, at the option.
    let budget = scene("twopatch.gn").replace("gn_render top threshold 0.001", "gn_render top budget 1000001");
    let p: Value = post_script(&server, &budget).await.json().await;
    assert_eq!((p["status"].as_u64(), p["code"].as_str()), (Some(422), Some("scene_too_large")));
    assert_eq!(p["limit"]["name"], "max_elements");
    assert_eq!(p["limit"]["value"], 1_000_000);
    let line = budget.lines().count() as u64;
    assert_eq!((p["errors"][0]["line"].as_u64(), p["errors"][0]["column"].as_u64()), (Some(line), Some(22)), "{p}");

    // Not UTF-8: 422 at the byte.
    let r = server
        .post("/v1/jobs")
        .header("Content-Type", "text/plain")
        .body(b"set a 1\nset \xff 2\n".to_vec())
        .send()
        .await
        .unwrap();
    let p: Value = r.json().await;
    assert_eq!((p["errors"][0]["line"].as_u64(), p["errors"][0]["column"].as_u64()), (Some(2), Some(5)));

    // Over the body limit: 413.
    let r = post_script(&server, &"#".repeat(5000)).await;
    assert_eq!(r.status(), 413);
    assert_eq!(r.json().await["code"], "body_too_large");

    // Wrong media type: 415.
    let r = server.post("/v1/jobs").header("Content-Type", "application/json").body("{}").send().await.unwrap();
    assert_eq!(r.status(), 415);
    let r = server.post("/v1/jobs").body("x").send().await.unwrap();
    assert_eq!(r.status(), 415);

    // Unknown job: 404, for a well-formed id and for garbage.
    for id in ["00000000-0000-4000-8000-000000000000", "not-a-job"] {
        let r = server.get(&format!("/v1/jobs/{id}")).send().await.unwrap();
        assert_eq!(r.status(), 404);
        assert_eq!(r.json().await["code"], "job_not_found");
    }
    let r = server.get("/v1/nothing").send().await.unwrap();
    assert_eq!(r.status(), 404);

    // Bad list parameters: 400.
    let r = server.get("/v1/jobs?status=done").send().await.unwrap();
    assert_eq!(r.status(), 400);
    let r = server.get("/v1/jobs?limit=0").send().await.unwrap();
    assert_eq!(r.status(), 400);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_queue_says_when_to_retry_and_cancel_frees_the_worker() {
    let server = Server::start(Config { workers: 1, queue_limit: 1, ..config() }).await;
    let long = submit(&server, &endless_scene()).await;
    wait_for(&server, &long, Duration::from_secs(30), status_is("running")).await;
    let waiting = submit(&server, &scene("twopatch.gn")).await;

    // The image of an unfinished job: 409.
    let r = server.get(&format!("/v1/jobs/{long}/image.png")).send().await.unwrap();
    assert_eq!(r.status(), 409);
    assert_eq!(r.json().await["code"], "job_not_finished");

    // One running, one queued, queue limit 1: the next is refused with Retry-After.
    let r = post_script(&server, &scene("twopatch.gn")).await;
    assert_eq!(r.status(), 429);
    assert!(r.header("retry-after").unwrap().parse::<u64>().unwrap() >= 1);
    assert_eq!(r.json().await["code"], "queue_full");

    // A queued job can be cancelled at once.
    let extra_queue = server.post(&format!("/v1/jobs/{waiting}/cancel")).send().await.unwrap();
    assert_eq!(extra_queue.status(), 200);
    assert_eq!(extra_queue.json().await["status"], "canceled");
    let next = submit(&server, &scene("twopatch.gn")).await;

    // Cancel the running job: it stops within a shot, and the worker takes the next job.
    let asked = Instant::now();
    let r = server.post(&format!("/v1/jobs/{long}/cancel")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.json().await["cancel_requested"], true);
    let canceled = wait_for(&server, &long, Duration::from_secs(10), finished).await;
    assert_eq!(canceled["status"], "canceled");
    assert!(asked.elapsed() < Duration::from_secs(5), "cancel took {:?}", asked.elapsed());
    // Cancel is idempotent.
    let again = server.post(&format!("/v1/jobs/{long}/cancel")).send().await.unwrap();
    assert_eq!(again.status(), 200);
    assert_eq!(wait_for(&server, &next, Duration::from_secs(30), finished).await["status"], "succeeded");
    // Cancelling a finished job is a conflict; deleting it removes it.
    let r = server.post(&format!("/v1/jobs/{next}/cancel")).send().await.unwrap();
    assert_eq!(r.status(), 409);
    let r = server.delete(&format!("/v1/jobs/{next}")).send().await.unwrap();
    assert_eq!(r.status(), 204);
    let r = server.get(&format!("/v1/jobs/{next}/image.png")).send().await.unwrap();
    assert_eq!(r.status(), 404);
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
    let r = server.get("/v1/jobs").send().await.unwrap();
    assert_eq!(r.status(), 401);
    assert_eq!(r.header("content-type"), Some("application/problem+json"));
    assert_eq!(r.json().await["code"], "unauthorized");
    let r = server.get("/v1/jobs").bearer_auth("wrong").send().await.unwrap();
    assert_eq!(r.status(), 401);
    let r = server.get("/v1/jobs").bearer_auth("s3cret").send().await.unwrap();
    assert_eq!(r.status(), 200);
    // Health and metrics stay open for probes.
    assert_eq!(server.get("/healthz").send().await.unwrap().status(), 200);

    let preflight = |origin: &'static str| {
        server
            .request("OPTIONS", "/v1/jobs")
            .header("Origin", origin)
            .header("Access-Control-Request-Method", "POST")
            .header("Access-Control-Request-Headers", "authorization, content-type")
            .send()
    };
    let ok = preflight(allowed).await.unwrap();
    assert!((200..300).contains(&ok.status()), "{}", ok.status());
    assert_eq!(ok.header("access-control-allow-origin"), Some(allowed));
    let methods = ok.header("access-control-allow-methods").unwrap().to_ascii_uppercase();
    assert!(methods.contains("POST"), "{methods}");
    let other = preflight("https://evil.example").await.unwrap();
    assert!(other.header("access-control-allow-origin").is_none());
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn etag_polls_get_304_until_the_job_changes() {
    let server = Server::start(Config { workers: 1, ..config() }).await;
    let long = submit(&server, &endless_scene()).await;
    let queued = submit(&server, &scene("twopatch.gn")).await;
    let r = server.get(&format!("/v1/jobs/{queued}")).send().await.unwrap();
    let tag = r.header("etag").unwrap().to_string();
    let r = server.get(&format!("/v1/jobs/{queued}")).header("If-None-Match", tag.clone()).send().await.unwrap();
    assert_eq!(r.status(), 304);
    server.post(&format!("/v1/jobs/{long}/cancel")).send().await.unwrap();
    wait_for(&server, &queued, Duration::from_secs(30), finished).await;
    let r = server.get(&format!("/v1/jobs/{queued}")).header("If-None-Match", tag).send().await.unwrap();
    assert_eq!(r.status(), 200);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_event_stream_delivers_progress_and_then_the_final_status() {
    let server = Server::start(config()).await;
    let id = submit(&server, &small_cornell(5, 100)).await;
    let r = server.get(&format!("/v1/jobs/{id}/events")).send().await.unwrap();
    assert_eq!(r.header("content-type"), Some("text/event-stream"));
    let mut stream = r.events();
    let mut events: Vec<(String, Value)> = Vec::new();
    // The stream ends by itself after the final status.
    let read = tokio::time::timeout(Duration::from_secs(120), async {
        while let Some(event) = stream.next_event(Duration::from_secs(60)).await.unwrap() {
            let data = event.json();
            events.push((event.name, data));
        }
    });
    read.await.expect("the stream ends after the final status");
    assert_eq!(events.first().unwrap().0, "status");
    let (last_name, last) = events.last().unwrap();
    assert_eq!((last_name.as_str(), last["status"].as_str()), ("status", Some("succeeded")));
    let progress: Vec<&Value> = events.iter().filter(|(n, _)| n == "progress").map(|(_, v)| v).collect();
    assert!(!progress.is_empty(), "{events:?}");
    assert!(progress.windows(2).all(|w| w[0]["shots"].as_u64() < w[1]["shots"].as_u64()));
    assert!(events.iter().any(|(n, v)| n == "frame" && v["shot"] == 100), "{events:?}");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn many_concurrent_jobs_and_pollers_all_finish_once() {
    let server = std::sync::Arc::new(Server::start(config()).await);
    let script = scene("twopatch.gn").replace("subdivide 9 9", "subdivide 5 5");
    let submits = (0..24).map(|_| {
        let s = server.clone();
        let script = script.clone();
        tokio::spawn(async move { submit(&*s, &script).await })
    });
    let mut ids = Vec::new();
    for s in submits {
        ids.push(s.await.unwrap());
    }
    let pollers = ids.iter().cloned().map(|id| {
        let s = server.clone();
        tokio::spawn(async move { wait_for(&*s, &id, Duration::from_secs(120), finished).await })
    });
    for p in pollers {
        let job = p.await.unwrap();
        assert_eq!(job["status"], "succeeded");
        assert_eq!(job["attempts"], 1, "run once: {job}");
    }
    // Listing: newest first, paged by cursor, filtered by status.
    let page: Value = server.get("/v1/jobs?limit=10&status=succeeded").send().await.unwrap().json().await;
    let jobs = page["jobs"].as_array().unwrap();
    assert_eq!(jobs.len(), 10);
    assert_eq!(jobs[0]["id"], ids[23].as_str());
    let cursor = page["next_cursor"].as_str().unwrap();
    let page2: Value = server.get(&format!("/v1/jobs?limit=20&cursor={cursor}")).send().await.unwrap().json().await;
    assert_eq!(page2["jobs"].as_array().unwrap().len(), 14);
    assert_eq!(page2["jobs"][0]["id"], ids[13].as_str());
    assert!(page2["next_cursor"].is_null());
    // The node counts a job it finished just after the store shows it finished.
    let counted = "gnrad_jobs_finished_total{status=\"succeeded\"} 24\n";
    let started = std::time::Instant::now();
    let metrics = loop {
        let metrics = server.get("/metrics").send().await.unwrap().text().await.unwrap();
        if metrics.contains(counted) || started.elapsed() > Duration::from_secs(10) {
            break metrics;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    assert!(metrics.contains(counted), "{metrics}");
    assert!(metrics.contains("gnrad_jobs{status=\"succeeded\"} 24\n"), "{metrics}");
    assert!(metrics.contains("gnrad_solve_seconds_count 24\n"));
    if let Ok(server) = std::sync::Arc::try_unwrap(server) {
        server.stop().await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_ends_event_streams_and_stops_running_solves() {
    let server = Server::start(Config { workers: 1, ..config() }).await;
    let long = submit(&server, &endless_scene()).await;
    wait_for(&server, &long, Duration::from_secs(30), status_is("running")).await;
    let mut events = server.get(&format!("/v1/jobs/{long}/events")).send().await.unwrap().events();
    let first = events.next_event(Duration::from_secs(10)).await.unwrap().expect("a first event");
    assert_eq!(first.name, "status");
    let asked = Instant::now();
    server.stop().await; // returns only when the server and its workers have stopped
    assert!(asked.elapsed() < Duration::from_secs(10));
    // The stream ended (the connection closed) rather than hanging. Each read may wait
    // longer than the whole, so that only the end of the stream (or an error from a
    // closed connection) ends the loop in time.
    let rest = tokio::time::timeout(Duration::from_secs(5), async {
        while let Ok(Some(_)) = events.next_line(Duration::from_secs(10)).await {}
    });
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
        let r = server.request(method, &path).header("Content-Type", "text/plain").body("").send().await.unwrap();
        assert_ne!(r.status(), 405, "{method} {path}");
        if r.status() == 404 {
            // The fallback says `not_found`; a routed handler says the job is unknown.
            assert_eq!(r.json().await["code"], "job_not_found", "{method} {path} is not routed");
        }
    }
    server.stop().await;
}

/// The test client's guarantee: a server that accepts and never answers fails the
/// request with a timeout instead of hanging the test.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_silent_server_fails_the_request_instead_of_hanging_it() {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let base = format!("http://{}", listener.local_addr().unwrap());
    let held = tokio::spawn(async move { listener.accept().await.map(|(conn, _)| conn) });
    let asked = Instant::now();
    let r = client().get(format!("{base}/healthz")).timeout(Duration::from_millis(300)).send().await;
    let error = r.err().expect("no answer is an error");
    assert_eq!(error.kind(), std::io::ErrorKind::TimedOut, "{error}");
    assert!(asked.elapsed() < Duration::from_secs(5), "gave up after {:?}", asked.elapsed());
    drop(held.await.unwrap());
}
