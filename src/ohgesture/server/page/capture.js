"use strict";
// Audio worklet: hands the microphone's samples (the context's rate, mono) to the page as they come.
class Capture extends AudioWorkletProcessor {
  process(inputs) {
    const channel = inputs[0] && inputs[0][0];
    if (channel) this.port.postMessage(channel.slice(0));
    return true;
  }
}
registerProcessor("pcm-capture", Capture);
