// Connects to the GraspLook twin websocket, keeps the latest hello/state, sends commands.
//
// Uses System.Net.WebSockets.ClientWebSocket (no plug-in; not available in WebGL builds).
// The socket is read on a worker thread; messages are parsed there and handed to Unity's
// main thread in Update(), where the events fire. Only the newest state of a frame is
// delivered (StateReceived fires at most once per Update): the twin runs at 50 Hz, a
// headset renders at 72-120 Hz, so nothing is lost that matters and nothing piles up.
//
// With compactEncoding (the default) it asks for the "grasplook.msgpack" subprotocol and rebuilds
// whole states from its deltas (TwinCompact.cs); a server without it answers in JSON, which is
// read as before. Either way StateReceived gets whole states.

using System;
using System.Collections.Concurrent;
using System.Collections.Generic;
using System.Net.WebSockets;
using System.Text;
using System.Threading;
using System.Threading.Tasks;
using Newtonsoft.Json;
using Newtonsoft.Json.Linq;
using UnityEngine;

namespace GraspLook.Twin
{
    public sealed class TwinConnection : MonoBehaviour
    {
        [Tooltip("ws://HOST:8765/twin of the GraspLook server")]
        public string url = "ws://127.0.0.1:8765/twin";
        [Tooltip("The server's [security] control_token; empty when the server has none")]
        public string controlToken = "";
        [Tooltip("Camera ids (hello.cameras) to receive frames of (VideoFrameReceived); empty: none")]
        public List<string> streamCameras = new List<string>();
        public float pingIntervalS = 1.0f;
        public float reconnectDelayS = 1.0f;
        [Tooltip("Ask for the compact encoding (grasplook.msgpack): about 5 kB/s of twin instead of about 130 kB/s")]
        public bool compactEncoding = true;

        public event Action<Hello> HelloReceived;
        public event Action<State> StateReceived;
        public event Action<JObject> ReplyReceived;        // ack or error, as sent
        public event Action<VideoFrame> VideoFrameReceived;  // header + one complete JPEG, newest per camera per Update
        public event Action<bool> ConnectionChanged;

        public bool Connected { get; private set; }
        public bool CompactInUse { get; private set; }     // the server agreed to grasplook.msgpack
        public Hello Hello { get; private set; }
        public State LatestState { get; private set; }
        public double RoundTripS { get; private set; } = double.NaN;
        public long DroppedStates { get; private set; }     // seq gaps: the server skipped states for us

        private readonly ConcurrentQueue<object> _inbox = new ConcurrentQueue<object>();
        private readonly Dictionary<int, VideoFrame> _newestFrames = new Dictionary<int, VideoFrame>();
        private readonly SemaphoreSlim _sendLock = new SemaphoreSlim(1, 1);
        private ClientWebSocket _socket;
        private CancellationTokenSource _cancel;
        private long _nextId = 1;
        private float _nextPingAt;
        private readonly System.Diagnostics.Stopwatch _clock = System.Diagnostics.Stopwatch.StartNew();

        private sealed class Status { public bool Up; }

        private void OnEnable()
        {
            _cancel = new CancellationTokenSource();
            var token = _cancel.Token;
            Task.Run(() => RunAsync(token));
        }

        private void OnDisable()
        {
            _cancel?.Cancel();
            _socket?.Dispose();
            _socket = null;
        }

        private async Task RunAsync(CancellationToken cancel)
        {
            bool offerCompact = compactEncoding;
            while (!cancel.IsCancellationRequested)
            {
                bool opened = false;
                using (var socket = new ClientWebSocket())
                {
                    try
                    {
                        if (offerCompact) socket.Options.AddSubProtocol(CompactCodec.SubProtocol);
                        await socket.ConnectAsync(new Uri(url), cancel);
                        opened = true;
                        _socket = socket;
                        CompactInUse = socket.SubProtocol == CompactCodec.SubProtocol;
                        _inbox.Enqueue(new Status { Up = true });
                        await ReceiveLoopAsync(socket, CompactInUse, cancel);
                    }
                    catch (Exception e) when (!(e is OperationCanceledException))
                    {
                        Debug.LogWarning($"GraspLook twin {url}: {e.Message}");
                        // a handshake refused while offering the compact encoding: the next try offers none
                        if (!opened && compactEncoding) offerCompact = !offerCompact;
                    }
                    catch (OperationCanceledException) { }
                    finally
                    {
                        _socket = null;
                        _inbox.Enqueue(new Status { Up = false });
                    }
                }
                try { await Task.Delay(TimeSpan.FromSeconds(reconnectDelayS), cancel); }
                catch (OperationCanceledException) { }
            }
        }

        private async Task ReceiveLoopAsync(ClientWebSocket socket, bool compact, CancellationToken cancel)
        {
            var buffer = new byte[64 * 1024];
            var message = new System.IO.MemoryStream();
            var deltas = new CompactDeltaDecoder();
            var parts = new FramePartAssembler();
            while (socket.State == WebSocketState.Open)
            {
                var result = await socket.ReceiveAsync(new ArraySegment<byte>(buffer), cancel);
                if (result.MessageType == WebSocketMessageType.Close) return;
                message.Write(buffer, 0, result.Count);
                if (!result.EndOfMessage) continue;
                byte[] bytes = message.ToArray();
                message.SetLength(0);
                if (result.MessageType == WebSocketMessageType.Binary && compact && FramePartAssembler.IsPart(bytes))
                {
                    bytes = parts.Add(bytes);   // a compact connection's video comes in parts
                    if (bytes == null) continue;
                }
                if (result.MessageType == WebSocketMessageType.Binary && compact && !CompactCodec.IsVideo(bytes))
                {
                    try
                    {
                        var decoded = CompactCodec.Decode(bytes);
                        object kind;
                        decoded.TryGetValue("type", out kind);
                        if ((kind as string) == "state" || (kind as string) == "objects")
                        {
                            decoded = deltas.Apply(decoded);   // a whole state, or null after objects
                            if (decoded == null) continue;
                        }
                        _inbox.Enqueue(Parse(CompactCodec.ToJson(decoded)));
                    }
                    catch (Exception e) when (e is FormatException || e is JsonException)
                    {
                        Debug.LogWarning($"GraspLook twin {url}: unreadable compact message: {e.Message}");
                    }
                    continue;
                }
                if (result.MessageType == WebSocketMessageType.Binary)
                {
                    VideoFrame frame;
                    if (VideoFrame.TryParse(bytes, out frame)) _inbox.Enqueue(frame);
                    else Debug.LogWarning($"GraspLook twin {url}: binary message is not a GLV1 video frame");
                    continue;
                }
                try
                {
                    _inbox.Enqueue(Parse(Encoding.UTF8.GetString(bytes)));
                }
                catch (JsonException e)   // one bad message is skipped, the connection stays
                {
                    Debug.LogWarning($"GraspLook twin {url}: unreadable message: {e.Message}");
                }
            }
        }

        private static object Parse(string text)
        {
            var json = JObject.Parse(text);
            switch ((string)json["type"])
            {
                case "hello": return json.ToObject<Hello>();
                case "state": return json.ToObject<State>();
                case "pong": return json.ToObject<Pong>();
                default: return json;   // ack, error, and types newer than this kit
            }
        }

        private void Update()
        {
            State newest = null;
            _newestFrames.Clear();
            while (_inbox.TryDequeue(out object item))
            {
                if (item is Status)
                {
                    var status = (Status)item;
                    Connected = status.Up;
                    if (!status.Up) Hello = null;
                    ConnectionChanged?.Invoke(status.Up);
                }
                else if (item is Hello)
                {
                    var hello = (Hello)item;
                    Hello = hello;
                    if (!string.IsNullOrEmpty(controlToken)) Send(new Auth { Token = controlToken });
                    foreach (var id in streamCameras) Send(new CameraCommand { Camera = id, Enabled = true });
                    HelloReceived?.Invoke(hello);
                }
                else if (item is State)
                {
                    var state = (State)item;
                    if (LatestState != null && state.Seq > LatestState.Seq + 1)
                        DroppedStates += state.Seq - LatestState.Seq - 1;
                    LatestState = state;
                    newest = state;
                }
                else if (item is Pong)
                {
                    var pong = (Pong)item;
                    if (pong.ClientT.HasValue) RoundTripS = Now() - pong.ClientT.Value;
                }
                else if (item is JObject)
                {
                    ReplyReceived?.Invoke((JObject)item);
                }
                else if (item is VideoFrame)
                {
                    var frame = (VideoFrame)item;
                    _newestFrames[frame.CameraIndex] = frame;   // newest frame wins per camera
                }
            }
            if (newest != null) StateReceived?.Invoke(newest);
            foreach (var frame in _newestFrames.Values) VideoFrameReceived?.Invoke(frame);
            if (Connected && Time.unscaledTime >= _nextPingAt)
            {
                _nextPingAt = Time.unscaledTime + pingIntervalS;
                Send(new Ping { ClientT = Now() });
            }
        }

        private double Now() { return _clock.Elapsed.TotalSeconds; }

        /// Opt in to (or out of) one camera's frames, now and after every reconnect.
        public void StreamCamera(string cameraId, bool enabled)
        {
            if (enabled && !streamCameras.Contains(cameraId)) streamCameras.Add(cameraId);
            if (!enabled) streamCameras.Remove(cameraId);
            Send(new CameraCommand { Camera = cameraId, Enabled = enabled });
        }

        /// Age of a frame now, s: server-monotonic capture time against this machine's wall clock
        /// through the frame's own wall-clock stamp (same host or NTP-synced clocks).
        public static double FrameAgeS(VideoFrame frame)
        {
            return (DateTime.UtcNow - new DateTime(1970, 1, 1, 0, 0, 0, DateTimeKind.Utc)).TotalSeconds - frame.CaptureWallS;
        }

        /// Sends a message class from TwinMessages.cs with a fresh id; returns the id
        /// (match it against ReplyReceived's "id"), or -1 when not connected.
        public long Send(object message)
        {
            var socket = _socket;
            if (socket == null || socket.State != WebSocketState.Open) return -1;
            long id = Interlocked.Increment(ref _nextId);
            var command = message as CommandMessage;
            if (command != null)
            {
                command.Id = id;
                if (command.Token == null && !string.IsNullOrEmpty(controlToken)) command.Token = controlToken;
            }
            else if (message is Ping) ((Ping)message).Id = id;
            else if (message is Auth) ((Auth)message).Id = id;
            byte[] bytes = Encoding.UTF8.GetBytes(JsonConvert.SerializeObject(message));
            _ = SendAsync(socket, bytes);
            return id;
        }

        private async Task SendAsync(ClientWebSocket socket, byte[] bytes)
        {
            await _sendLock.WaitAsync();   // ClientWebSocket allows one send at a time
            try
            {
                await socket.SendAsync(new ArraySegment<byte>(bytes), WebSocketMessageType.Text, true, CancellationToken.None);
            }
            catch (Exception e)
            {
                Debug.LogWarning($"GraspLook twin {url}: send failed: {e.Message}");
            }
            finally
            {
                _sendLock.Release();
            }
        }
    }
}
