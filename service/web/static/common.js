/* Shared by the console pages: JSON API calls with the CSRF token, readable errors, e-stop. */
"use strict";

const navstudy = (() => {
  class ApiError extends Error {
    constructor(status, data, message) {
      super(message);
      this.status = status;
      this.data = data;
    }
  }

  const csrfToken = () => document.querySelector('meta[name="csrf-token"]').content;

  function detailText(data) {
    if (!data || data.detail === undefined) return "no details given";
    if (typeof data.detail === "string") return data.detail;
    if (Array.isArray(data.detail)) {
      return data.detail
        .map((d) => `${(d.loc || []).filter((p) => p !== "body").join(".")}: ${d.msg}`)
        .join("; ");
    }
    return JSON.stringify(data.detail);
  }

  /* What went wrong and what to do about it, for a person standing next to a robot. */
  function explain(status, data) {
    const detail = detailText(data);
    switch (status) {
      case 0:
        return "The service did not answer: check the laptop's network connection, then try again.";
      case 401:
        return "You are logged out. Reload the page and log in again.";
      case 403:
        return `Not allowed: ${detail}.`;
      case 404:
        return `${detail}. Reload the page: it may be out of date.`;
      case 409:
        if (data && data.advice) return `${detail}. ${data.advice}`;
        return `${detail}. The schedule shows each trial's current state; choose a step that fits it.`;
      case 422:
        return `Please correct this: ${detail}.`;
      case 503:
        return `${detail}. Check that the runtime is running on the robot and that the network reaches it, then press the button again. In danger, use the robot's hardware stop.`;
      default:
        return `The service failed (${status}): ${detail}. Try again; if it keeps failing, check the service log.`;
    }
  }

  async function api(method, path, body) {
    const init = {
      method,
      credentials: "same-origin",
      headers: { Accept: "application/json", "X-CSRF-Token": csrfToken() },
    };
    if (body !== undefined) {
      init.headers["Content-Type"] = "application/json";
      init.body = JSON.stringify(body);
    }
    let reply;
    try {
      reply = await fetch(path, init);
    } catch (error) {
      throw new ApiError(0, null, explain(0, null));
    }
    let data = null;
    try {
      data = await reply.json();
    } catch (error) {
      data = null;
    }
    if (!reply.ok) throw new ApiError(reply.status, data, explain(reply.status, data));
    return data;
  }

  /* A time as the experimenter reads clocks: the browser's own time zone, with its name. */
  function clock(date) {
    return date.toLocaleTimeString([], { hour12: false, timeZoneName: "short" });
  }

  /* The server writes stored times in UTC (<time datetime=…>); show them in local time. */
  function localTimes() {
    document.querySelectorAll("time[datetime]").forEach((element) => {
      const moment = new Date(element.getAttribute("datetime"));
      if (Number.isNaN(moment.getTime())) return;
      element.textContent =
        element.dataset.style === "date"
          ? moment.toLocaleDateString()
          : moment.toLocaleString([], {
              year: "numeric",
              month: "2-digit",
              day: "2-digit",
              hour: "2-digit",
              minute: "2-digit",
              hour12: false,
              timeZoneName: "short",
            });
    });
  }

  /* The robot's safety state, read from the runtime's status through the service on every page
     (never remembered by a page: a latched e-stop still shows after a reload), as a banner with
     the action it needs. Pages that need more (the runner) follow it with onSafety. Reads may
     be answered out of order (a slow one, then the e-stop button's own): an answer older than
     the one shown is dropped, so a status from before an e-stop never shows after it. */
  const SAFETY_POLL_MS = 700;
  const safetyListeners = [];
  let safety = null;
  let safetyAsked = 0;
  let safetyShown = 0;

  function onSafety(listener) {
    safetyListeners.push(listener);
    if (safety) listener(safety);
  }

  function showSafety(next) {
    safety = next;
    const banner = document.getElementById("safety");
    if (banner) {
      banner.hidden = !next.headline;
      banner.dataset.state = next.state;
      document.getElementById("safety-headline").textContent = next.headline;
      document.getElementById("safety-action").textContent = next.action;
    }
    const release = document.querySelector(".safety-release");
    if (release) release.hidden = next.state !== "estop";
    document.querySelector(".estop")?.classList.toggle("engaged", next.state === "estop");
    safetyListeners.forEach((listener) => listener(next));
  }

  async function readSafety() {
    const banner = document.getElementById("safety");
    if (!banner) return;
    const asked = ++safetyAsked;
    let next;
    try {
      next = (await api("GET", `/api/robots/${banner.dataset.robot}/status`)).safety;
    } catch (error) {
      next = {
        state: "lost",
        headline: "The robot's state is unknown.",
        action: `${error.message} In danger, use the robot's hardware stop.`,
      };
    }
    if (asked < safetyShown) return;
    safetyShown = asked;
    showSafety(next);
  }

  function watchSafety() {
    if (!document.getElementById("safety")) return;
    readSafety();
    setInterval(readSafety, SAFETY_POLL_MS);
  }

  /* The emergency stop in the top bar (and Release in the banner): always answers, and says
     whether the runtime confirmed. */
  function setUpEstop() {
    const box = document.querySelector(".estop");
    if (!box) return;
    const result = box.querySelector(".estop-result");
    document.querySelectorAll("button[data-engage]").forEach((button) => {
      button.addEventListener("click", async () => {
        const engage = button.dataset.engage === "true";
        result.textContent = engage ? "Stopping…" : "Releasing…";
        try {
          const reply = await api("POST", `/api/robots/${box.dataset.robot}/estop`, { engage });
          if (reply.confirmed) {
            result.textContent = engage
              ? "E-stop engaged: confirmed by the runtime."
              : "E-stop released: confirmed by the runtime.";
            box.classList.remove("unconfirmed");
          } else {
            result.textContent = `NOT confirmed: ${reply.error || "the runtime did not confirm"}. Use the robot's hardware stop now.`;
            box.classList.add("unconfirmed");
            box.querySelector(".estop-release").hidden = false;
          }
        } catch (error) {
          result.textContent = `NOT confirmed: ${error.message} Use the robot's hardware stop now.`;
          box.classList.add("unconfirmed");
        }
        readSafety();
      });
    });
  }

  /* A <select data-autosubmit> sends its form when changed: the content security policy
     allows no inline handler (onchange="..."), and a choice that needs a second click to
     apply is easy to miss. */
  function autosubmit() {
    document.querySelectorAll("select[data-autosubmit]").forEach((select) => {
      select.addEventListener("change", () => select.form.requestSubmit());
    });
  }

  document.addEventListener("DOMContentLoaded", () => {
    setUpEstop();
    localTimes();
    watchSafety();
    autosubmit();
  });
  return { api, explain, ApiError, clock, onSafety };
})();
