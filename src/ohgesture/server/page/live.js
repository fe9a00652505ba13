"use strict";
// The live page: speech from a file (sent at real-time pace while it plays) or from the microphone goes
// to WS /v1/stream as PCM16; the motion frames that come back move the figure as they arrive. The lag
// of a frame is the wall time it arrived minus the wall time its audio was sent.
(() => {
  const CHUNK_SECONDS = 0.1;
  const RATE = 16000;
  const token = new URLSearchParams(location.search).get("token");
  const element = (id) => document.getElementById(id);
  const statusLine = element("status");
  const lagLine = element("lag");
  let model = null;
  let figure = null;
  let session = null;

  fetch("/v1/model", { headers: token ? { Authorization: `Bearer ${token}` } : {} })
    .then((response) => (response.ok ? response.json() : Promise.reject(new Error(`HTTP ${response.status}`))))
    .then(setup, (error) => show("error", `cannot read the model: ${error.message}`));

  function setup(info) {
    model = info;
    figure = new Figure(element("view"), info);
    figure.draw(null);
    element("model").textContent = `${info.family}, ${info.fps} fps, ${info.joints.length} joints`;
    for (const name of info.emotions) element("emotion").add(new Option(name, name));
    for (const mode of info.stream_modes) element("mode").add(new Option(mode, mode));
    element("file").addEventListener("change", (event) => {
      const file = event.target.files[0];
      if (file) run(() => streamFile(file));
    });
    element("microphone").addEventListener("click", () => run(streamMicrophone));
    element("stop").addEventListener("click", () => session && session.stop());
    requestAnimationFrame(tick);
  }

  function show(state, text) {
    statusLine.dataset.state = state;
    statusLine.textContent = text;
  }

  function run(start) {
    if (session) session.stop();
    start().catch((error) => show("error", error.message));
  }

  // One stream: the socket, the frames received, when each piece of audio was sent.
  class Session {
    constructor(sampleRate) {
      this.sampleRate = sampleRate;
      this.frames = [];
      this.sends = []; // [wall ms, seconds of audio sent by then]
      this.sent = 0; // samples
      this.lags = [];
      this.ended = false;
      this.stopped = false;
      this.finished = false;
      this.clock = () => 0; // seconds of speech heard so far
      this.onStop = () => {};
    }

    open() {
      const scheme = location.protocol === "https:" ? "wss" : "ws";
      const query = token ? `?token=${encodeURIComponent(token)}` : "";
      this.socket = new WebSocket(`${scheme}://${location.host}/v1/stream${query}`);
      const start = { sample_rate: this.sampleRate, mode: element("mode").value };
      if (element("emotion").value) start.emotion = element("emotion").value;
      return new Promise((resolve, reject) => {
        this.socket.onopen = () => this.socket.send(JSON.stringify(start));
        this.socket.onmessage = (event) => {
          const message = JSON.parse(event.data);
          if (message.type === "ready") resolve(this);
          else if (message.type === "error") reject(new Error(message.message));
          this.receive(message);
        };
        this.socket.onclose = (event) => {
          reject(new Error(`the server closed the stream (${event.code})`));
          if (!this.finished && statusLine.dataset.state !== "error") {
            show("error", `the stream closed early (code ${event.code})`);
          }
          this.finished = true;
          this.stop();
        };
      });
    }

    send(samples) {
      const pcm = new Int16Array(samples.length);
      samples.forEach((v, i) => { pcm[i] = Math.max(-32768, Math.min(32767, Math.round(v * 32767))); });
      this.socket.send(pcm.buffer);
      this.sent += samples.length;
      this.sends.push([performance.now(), this.sent / this.sampleRate]);
    }

    end() {
      if (this.ended || this.socket.readyState !== WebSocket.OPEN) return;
      this.ended = true;
      this.socket.send(JSON.stringify({ type: "end" }));
      element("stop").disabled = true;
    }

    stop() {
      if (this.stopped) return;
      this.stopped = true;
      this.onStop();
      this.end();
    }

    // Wall time (ms) at which the audio up to `seconds` had been sent.
    sentAt(seconds) {
      const index = this.sends.findIndex(([, upTo]) => upTo >= seconds);
      return (index < 0 ? this.sends[this.sends.length - 1] : this.sends[index])[0];
    }

    receive(message) {
      if (message.type === "motion") {
        const now = performance.now();
        for (let i = 0; i < message.count; i += 1) {
          this.frames.push({ root: message.root[i], rotations: message.rotations[i] });
          this.lags.push((now - this.sentAt((message.start + i) / message.fps)) / 1000);
        }
        statusLine.dataset.frames = this.frames.length;
        show("streaming", `streaming: ${this.frames.length} frames received`);
        showLag(this.lags);
      } else if (message.type === "done") {
        this.finished = true;
        show("done", `done: ${message.frames} frames (${(message.frames / model.fps).toFixed(2)} s)`);
      } else if (message.type === "error") {
        this.finished = true;
        show("error", `error: ${message.message}`);
      }
    }
  }

  function showLag(lags) {
    const sorted = [...lags].sort((a, b) => a - b);
    const p95 = sorted[Math.min(sorted.length - 1, Math.floor(0.95 * sorted.length))];
    const last = lags[lags.length - 1];
    lagLine.dataset.last = last.toFixed(3);
    lagLine.dataset.p95 = p95.toFixed(3);
    lagLine.textContent = `lag: ${last.toFixed(2)} s now, ${p95.toFixed(2)} s at the 95th percentile`;
  }

  async function streamFile(file) {
    const context = new AudioContext({ sampleRate: RATE });
    const buffer = await context.decodeAudioData(await file.arrayBuffer());
    const samples = mono(buffer);
    session = await new Session(context.sampleRate).open();
    element("stop").disabled = false;
    const player = context.createBufferSource();
    player.buffer = buffer;
    player.connect(context.destination);
    context.resume().then(() => player.start(), () => {});
    const origin = performance.now();
    const current = session;
    current.clock = () => (performance.now() - origin) / 1000;
    const timer = setInterval(() => {
      const due = Math.min(samples.length, Math.floor(current.clock() * context.sampleRate));
      if (due > current.sent) current.send(samples.subarray(current.sent, due));
      if (current.sent >= samples.length) current.stop();
    }, 1000 * CHUNK_SECONDS);
    current.onStop = () => {
      clearInterval(timer);
      context.close();
    };
  }

  async function streamMicrophone() {
    const media = await navigator.mediaDevices.getUserMedia({
      audio: { channelCount: 1, echoCancellation: false, noiseSuppression: false, autoGainControl: false },
    });
    const context = new AudioContext({ sampleRate: RATE });
    await context.audioWorklet.addModule("/static/capture.js");
    const current = await new Session(context.sampleRate).open();
    session = current;
    element("stop").disabled = false;
    const source = context.createMediaStreamSource(media);
    const capture = new AudioWorkletNode(context, "pcm-capture");
    let pending = [];
    let pendingLength = 0;
    let heard = 0;
    const flush = () => {
      if (!pendingLength) return;
      const block = new Float32Array(pendingLength);
      let at = 0;
      for (const part of pending) { block.set(part, at); at += part.length; }
      pending = [];
      pendingLength = 0;
      if (!current.ended) current.send(block);
    };
    capture.port.onmessage = (event) => {
      pending.push(event.data);
      pendingLength += event.data.length;
      heard += event.data.length;
      if (pendingLength >= CHUNK_SECONDS * context.sampleRate) flush();
    };
    current.clock = () => heard / context.sampleRate;
    source.connect(capture).connect(context.destination); // the worklet outputs silence
    current.onStop = () => {
      flush();
      media.getTracks().forEach((track) => track.stop());
      context.close();
    };
  }

  function mono(buffer) {
    const out = new Float32Array(buffer.length);
    for (let c = 0; c < buffer.numberOfChannels; c += 1) {
      buffer.getChannelData(c).forEach((v, i) => { out[i] += v / buffer.numberOfChannels; });
    }
    return out;
  }

  // The figure shows the frame of the speech being heard, or the newest one if that has not come yet.
  function tick() {
    if (session && session.frames.length) {
      const wanted = Math.floor(session.clock() * model.fps);
      figure.draw(session.frames[Math.max(0, Math.min(wanted, session.frames.length - 1))]);
    }
    requestAnimationFrame(tick);
  }
})();
