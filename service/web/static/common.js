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
        if (data && data.robot_reply) {
          return `${detail}. Check the runtime's planner configuration, or abort this trial with a reason.`;
        }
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

  /* The emergency stop in the top bar: always answers, and says whether the runtime confirmed. */
  function setUpEstop() {
    const box = document.querySelector(".estop");
    if (!box) return;
    const result = box.querySelector(".estop-result");
    const release = box.querySelector(".estop-release");
    box.querySelectorAll("button[data-engage]").forEach((button) => {
      button.addEventListener("click", async () => {
        const engage = button.dataset.engage === "true";
        result.textContent = engage ? "Stopping…" : "Releasing…";
        try {
          const reply = await api("POST", `/api/robots/${box.dataset.robot}/estop`, { engage });
          if (reply.confirmed) {
            result.textContent = engage
              ? "E-stop engaged: confirmed by the runtime."
              : "E-stop released: confirmed by the runtime.";
            box.classList.toggle("engaged", engage);
            release.hidden = !engage;
          } else {
            result.textContent = `NOT confirmed: ${reply.error || "the runtime did not confirm"}. Use the robot's hardware stop now.`;
            box.classList.add("unconfirmed");
            release.hidden = false;
          }
        } catch (error) {
          result.textContent = `NOT confirmed: ${error.message} Use the robot's hardware stop now.`;
          box.classList.add("unconfirmed");
        }
      });
    });
  }

  document.addEventListener("DOMContentLoaded", setUpEstop);
  return { api, explain, ApiError };
})();
