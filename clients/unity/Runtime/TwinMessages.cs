// Message classes of the GraspLook twin websocket (docs/protocol.md), for Newtonsoft.Json
// (Unity package com.unity.nuget.newtonsoft-json).
//
// Every class names the JSON Schema definition it mirrors ([TwinSchema("...")], in
// docs/schema/twin.schema.json) and every field its JSON name ([JsonProperty("...")]);
// tests/clients/test_unity_schema.py checks names and types against the schema, so a field
// added to grasplook/twin/messages.py fails that test until it is added here too.
//
// Positions and rotations here are in the ROBOT BASE frame (right-handed, Z up, metres,
// rotation vectors in rad), exactly as sent. Convert with BaseFrame (BaseFrame.cs) once,
// where a value becomes a Unity Transform.

using System;
using System.Collections.Generic;
using Newtonsoft.Json;
using Newtonsoft.Json.Linq;

namespace GraspLook.Twin
{
    [AttributeUsage(AttributeTargets.Class)]
    public sealed class TwinSchemaAttribute : Attribute
    {
        public readonly string Definition;
        public TwinSchemaAttribute(string definition) { Definition = definition; }
    }

    // ---- server -> client ---------------------------------------------------------------

    [TwinSchema("KinematicsInfo")]
    public sealed class KinematicsInfo
    {
        [JsonProperty("d1")] public double D1;
        [JsonProperty("a2")] public double A2;
        [JsonProperty("a3")] public double A3;
        [JsonProperty("d4")] public double D4;
        [JsonProperty("d5")] public double D5;
        [JsonProperty("d6")] public double D6;
        [JsonProperty("tcp2flange_m")] public double[] Tcp2FlangeM;
    }

    [TwinSchema("Rates")]
    public sealed class Rates
    {
        [JsonProperty("twin_hz")] public double TwinHz;
        [JsonProperty("control_hz")] public double ControlHz;
    }

    [TwinSchema("WorkspaceInfo")]
    public sealed class WorkspaceInfo
    {
        [JsonProperty("center_m")] public double[] CenterM;
        [JsonProperty("radius_m")] public double RadiusM;
        [JsonProperty("floor_z_m")] public double FloorZM;
        [JsonProperty("keepout_radius_m")] public double KeepoutRadiusM;
    }

    [TwinSchema("ControlInfo")]
    public sealed class ControlInfo
    {
        [JsonProperty("token_required")] public bool TokenRequired;
        [JsonProperty("authorized")] public bool Authorized;
    }

    /// One video stream; its index in Hello.Cameras is the camera index of its frames (VideoFrame.cs).
    [TwinSchema("CameraInfo")]
    public sealed class CameraInfo
    {
        [JsonProperty("id")] public string Id;
        [JsonProperty("name")] public string Name;
        [JsonProperty("width")] public int Width;
        [JsonProperty("height")] public int Height;
        [JsonProperty("fps")] public double Fps;
        [JsonProperty("available")] public bool Available;
        [JsonProperty("reason")] public string Reason;      // why not available, else null
    }

    [TwinSchema("Hello")]
    public sealed class Hello
    {
        [JsonProperty("type")] public string Type = "hello";
        [JsonProperty("protocol")] public int Protocol;
        [JsonProperty("server")] public string Server;
        [JsonProperty("session_id")] public string SessionId;
        [JsonProperty("robot_model")] public string RobotModel;
        [JsonProperty("kinematics")] public KinematicsInfo Kinematics;
        [JsonProperty("rates")] public Rates Rates;
        [JsonProperty("classes")] public string[] Classes;
        [JsonProperty("workspace")] public WorkspaceInfo Workspace;
        [JsonProperty("control")] public ControlInfo Control;
        [JsonProperty("cameras")] public List<CameraInfo> Cameras = new List<CameraInfo>();
        [JsonProperty("viewer")] public ViewerInfo Viewer;     // null from servers before the WebXR view
        [JsonProperty("input")] public InputInfo Input;        // null from servers before select_input

        /// Index of the camera with this id in Cameras, or -1.
        public int CameraIndex(string id)
        {
            for (int i = 0; i < Cameras.Count; i++) if (Cameras[i].Id == id) return i;
            return -1;
        }
    }

    [TwinSchema("ViewerInfo")]
    public sealed class ViewerInfo
    {
        [JsonProperty("standing_offset_m")] public double[] StandingOffsetM;  // the VR operator's standing point, base frame, m
        [JsonProperty("class_size_m")] public JObject ClassSizeM;             // class -> [height, width], m
    }

    [TwinSchema("InputInfo")]
    public sealed class InputInfo
    {
        [JsonProperty("device")] public string Device;         // "haptic" | "xr"
        [JsonProperty("stale_s")] public double StaleS;        // an input stream silent this long disengages, s
        [JsonProperty("rate_hz")] public double RateHz;        // xr_input messages accepted per second
    }

    [TwinSchema("RobotTwin")]
    public sealed class RobotTwin
    {
        [JsonProperty("connected")] public bool Connected;
        [JsonProperty("q")] public double[] Q;                 // 6 joint angles, rad, base .. wrist 3
        [JsonProperty("tcp")] public double[] Tcp;             // x, y, z (m), rx, ry, rz (rotation vector, rad)
        [JsonProperty("gripper")] public double Gripper;       // 0 open .. 1 closed
        [JsonProperty("gripper_object")] public bool GripperObject;
        [JsonProperty("gripper_connected")] public bool GripperConnected;
        [JsonProperty("mode")] public string Mode;
        [JsonProperty("safety")] public string Safety;
        [JsonProperty("program_ready")] public bool ProgramReady;
        [JsonProperty("program_stopped_by_user")] public bool ProgramStoppedByUser;
    }

    [TwinSchema("TeleopTwin")]
    public sealed class TeleopTwin
    {
        [JsonProperty("engaged")] public bool Engaged;
        [JsonProperty("scale")] public int Scale;
        [JsonProperty("locks")] public string[] Locks;         // "x", "y", "z"
        [JsonProperty("mode")] public string Mode;             // "clutch" | "absolute"
        [JsonProperty("target")] public double[] Target;       // the operator's target, base frame, m; or null
        [JsonProperty("hold_reason")] public string HoldReason;
        [JsonProperty("following")] public bool Following;     // engaged and the arm is on the target
        // null, "singularity", "out_of_reach", "joint_limit", "workspace" or "speed": why the arm is not following
        [JsonProperty("limit")] public string Limit;
        [JsonProperty("following_error_m")] public double FollowingErrorM;  // target to commanded tool, m
        [JsonProperty("force")] public ForceTwin Force;        // null from servers without force feedback
        [JsonProperty("input")] public string Input = "haptic"; // "haptic" | "xr": the input device that may drive

        /// <summary>The operator's banner after a disengage they did not ask for (docs/protocol.md,
        /// hold_reason), or null while engaged or after their own release.</summary>
        public string DisengageMessage()
        {
            if (Engaged) return null;
            string why;
            switch (HoldReason)
            {
                case "host_stall": why = "this machine was paused by its host (a VM on shared CPUs) - the arm was stopped"; break;
                case "haptic_stale": why = "no input from the haptic device"; break;
                case "source_change": why = "another haptic sender took over"; break;
                case "robot_disconnected": why = "robot link down"; break;
                case "robot_safety_stop": why = "robot safety stop"; break;
                case "program_not_ready": why = "robot program not running"; break;
                case "stop_command": why = "stopped from the twin"; break;
                default: return null;
            }
            return "Disengaged: " + why + " - release and press the engage button to continue";
        }
    }

    [TwinSchema("ForceTwin")]
    public sealed class ForceTwin
    {
        [JsonProperty("haptic_n")] public double[] HapticN;    // N, haptic frame, as sent to the device
        [JsonProperty("base_n")] public double[] BaseN;        // the same force in the robot base frame, N
        [JsonProperty("gripper_n")] public double GripperN;    // N, positive resists closing
    }

    [TwinSchema("ObjectTwin")]
    public sealed class ObjectTwin
    {
        [JsonProperty("id")] public int Id;
        [JsonProperty("class")] public string Class;
        [JsonProperty("score")] public double Score;
        [JsonProperty("position")] public double[] Position;
        [JsonProperty("distance_bbox")] public double? DistanceBbox;
        [JsonProperty("distance_mask")] public double? DistanceMask;
        [JsonProperty("age")] public double Age;
        [JsonProperty("visible")] public bool Visible;   // inside the camera's latest view
        [JsonProperty("stale")] public bool Stale;       // not detected for [perception] stale_s
    }

    [TwinSchema("PerceptionTwin")]
    public sealed class PerceptionTwin
    {
        [JsonProperty("enabled")] public bool Enabled;
        [JsonProperty("reason")] public string Reason;
        [JsonExtensionData] public IDictionary<string, JToken> Extra;  // fps, errors, ... (open-ended)
    }

    [TwinSchema("State")]
    public sealed class State
    {
        [JsonProperty("type")] public string Type = "state";
        [JsonProperty("seq")] public long Seq;
        [JsonProperty("t")] public double T;
        [JsonProperty("robot")] public RobotTwin Robot;
        [JsonProperty("teleop")] public TeleopTwin Teleop;
        [JsonProperty("objects")] public List<ObjectTwin> Objects;
        [JsonProperty("perception")] public PerceptionTwin Perception;
        [JsonProperty("trial")] public JObject Trial;
    }

    // The compact encoding (grasplook.msgpack, docs/protocol.md): a state holds only the fields that
    // changed since the previous one (all of them when Full); objects come in ObjectsMessage.
    // TwinCompact.cs merges both back into a whole State.
    [TwinSchema("CompactState")]
    public sealed class CompactState
    {
        [JsonProperty("type")] public string Type = "state";
        [JsonProperty("seq")] public long Seq;
        [JsonProperty("t")] public double T;
        [JsonProperty("full")] public bool Full;
        [JsonProperty("robot")] public JObject Robot;            // changed fields of State.robot
        [JsonProperty("teleop")] public JObject Teleop;          // changed fields of State.teleop
        [JsonProperty("perception")] public JObject Perception;  // changed fields of State.perception
        [JsonProperty("trial")] public JObject Trial;
    }

    [TwinSchema("ObjectsMessage")]
    public sealed class ObjectsMessage
    {
        [JsonProperty("type")] public string Type = "objects";
        [JsonProperty("t")] public double T;          // each object's age is its age at T
        [JsonProperty("full")] public bool Full;      // all of them: replace the table
        [JsonProperty("objects")] public List<ObjectTwin> Objects;
        [JsonProperty("removed")] public List<int> Removed;
    }

    [TwinSchema("Ack")]
    public sealed class Ack
    {
        [JsonProperty("type")] public string Type = "ack";
        [JsonProperty("id")] public long? Id;
        [JsonProperty("command")] public string Command;
    }

    [TwinSchema("ErrorReply")]
    public sealed class ErrorReply
    {
        [JsonProperty("type")] public string Type = "error";
        [JsonProperty("id")] public long? Id;
        [JsonProperty("code")] public string Code;
        [JsonProperty("message")] public string Message;
    }

    [TwinSchema("Pong")]
    public sealed class Pong
    {
        [JsonProperty("type")] public string Type = "pong";
        [JsonProperty("id")] public long? Id;
        [JsonProperty("client_t")] public double? ClientT;
        [JsonProperty("server_t")] public double ServerT;
    }

    // ---- client -> server ---------------------------------------------------------------

    [TwinSchema("Ping")]
    public sealed class Ping
    {
        [JsonProperty("type")] public string Type = "ping";
        [JsonProperty("id")] public long? Id;
        [JsonProperty("client_t")] public double? ClientT;
    }

    [TwinSchema("Auth")]
    public sealed class Auth
    {
        [JsonProperty("type")] public string Type = "auth";
        [JsonProperty("id")] public long? Id;
        [JsonProperty("token")] public string Token;
    }

    /// Fields every command has; each subclass fixes Command and adds its own fields.
    public abstract class CommandMessage
    {
        [JsonProperty("type")] public readonly string Type = "command";
        [JsonProperty("id")] public long? Id;
        [JsonProperty("token", NullValueHandling = NullValueHandling.Ignore)] public string Token;
        [JsonProperty("command")] public readonly string Command;
        protected CommandMessage(string command) { Command = command; }
    }

    [TwinSchema("StopCommand")]
    public sealed class StopCommand : CommandMessage { public StopCommand() : base("stop") { } }

    [TwinSchema("EngageCommand")]
    public sealed class EngageCommand : CommandMessage { public EngageCommand() : base("engage") { } }

    [TwinSchema("DisengageCommand")]
    public sealed class DisengageCommand : CommandMessage { public DisengageCommand() : base("disengage") { } }

    [TwinSchema("SetScaleCommand")]
    public sealed class SetScaleCommand : CommandMessage
    {
        public SetScaleCommand() : base("set_scale") { }
        [JsonProperty("value")] public int Value;              // 1 .. 5
    }

    [TwinSchema("SetLocksCommand")]
    public sealed class SetLocksCommand : CommandMessage
    {
        public SetLocksCommand() : base("set_locks") { }
        [JsonProperty("axes")] public string[] Axes = new string[0];   // zero, one or two of "x", "y", "z"
    }

    [TwinSchema("SelectInputCommand")]
    public sealed class SelectInputCommand : CommandMessage
    {
        public SelectInputCommand() : base("select_input") { }
        [JsonProperty("value")] public string Value;           // "haptic" | "xr"; switching disengages
    }

    /// A WebXR-style controller as the input device (docs/xr.md): position in the BASE frame.
    [TwinSchema("XrInput")]
    public sealed class XrInput
    {
        [JsonProperty("type")] public string Type = "xr_input";
        [JsonProperty("id")] public long? Id;
        [JsonProperty("token", NullValueHandling = NullValueHandling.Ignore)] public string Token;
        [JsonProperty("seq")] public long Seq;
        [JsonProperty("t")] public double T;                   // the sender's clock, s
        [JsonProperty("position_m")] public double[] PositionM; // controller grip, base frame, m
        [JsonProperty("gripper")] public double Gripper;       // 0 open .. 1 closed
        [JsonProperty("engage")] public bool Engage;           // the dead-man is held
    }

    [TwinSchema("XrFeedback")]
    public sealed class XrFeedback
    {
        [JsonProperty("type")] public string Type = "xr_feedback";
        [JsonProperty("seq")] public long Seq;
        [JsonProperty("force_n")] public double[] ForceN;      // force on the hand, base frame, N
        [JsonProperty("gripper_n")] public double GripperN;
        [JsonProperty("engaged")] public bool Engaged;
        [JsonProperty("following")] public bool Following;
        [JsonProperty("clamped")] public bool Clamped;
    }

    [TwinSchema("SetModeCommand")]
    public sealed class SetModeCommand : CommandMessage
    {
        public SetModeCommand() : base("set_mode") { }
        [JsonProperty("value")] public string Value;           // "clutch" | "absolute"
    }

    [TwinSchema("CameraCommand")]
    public sealed class CameraCommand : CommandMessage
    {
        public CameraCommand() : base("camera") { }
        [JsonProperty("camera", NullValueHandling = NullValueHandling.Ignore)] public string Camera;  // null: the first camera
        [JsonProperty("enabled")] public bool Enabled;
    }

    /// Labels of a trial (all optional; null leaves the server's current value).
    public abstract class TrialLabelsBase : CommandMessage
    {
        protected TrialLabelsBase(string command) : base(command) { }
        [JsonProperty("participant", NullValueHandling = NullValueHandling.Ignore)] public string Participant;
        [JsonProperty("mode", NullValueHandling = NullValueHandling.Ignore)] public string Mode;
        [JsonProperty("attempt", NullValueHandling = NullValueHandling.Ignore)] public int? Attempt;    // 1 .. 1000
        [JsonProperty("target_class", NullValueHandling = NullValueHandling.Ignore)] public string TargetClass;
        [JsonProperty("target_m", NullValueHandling = NullValueHandling.Ignore)] public double[] TargetM;  // base frame
        [JsonProperty("note", NullValueHandling = NullValueHandling.Ignore)] public string Note;
    }

    [TwinSchema("TrialStartCommand")]
    public sealed class TrialStartCommand : TrialLabelsBase { public TrialStartCommand() : base("trial_start") { } }

    [TwinSchema("TrialLabelsCommand")]
    public sealed class TrialLabelsCommand : TrialLabelsBase { public TrialLabelsCommand() : base("trial_labels") { } }

    [TwinSchema("TrialStopCommand")]
    public sealed class TrialStopCommand : CommandMessage
    {
        public TrialStopCommand() : base("trial_stop") { }
        [JsonProperty("outcome")] public string Outcome = "success";     // "success" | "fail" | "abort"
    }

    [TwinSchema("TrialOutcomeCommand")]
    public sealed class TrialOutcomeCommand : CommandMessage
    {
        public TrialOutcomeCommand() : base("trial_outcome") { }
        [JsonProperty("outcome")] public string Outcome;                 // "success" | "fail" | "abort"
    }

    [TwinSchema("UnlockProtectiveStopCommand")]
    public sealed class UnlockProtectiveStopCommand : CommandMessage { public UnlockProtectiveStopCommand() : base("unlock_protective_stop") { } }

    [TwinSchema("ResendProgramCommand")]
    public sealed class ResendProgramCommand : CommandMessage { public ResendProgramCommand() : base("resend_program") { } }

    /// Hold-to-move for `grasplook calibrate hand-eye` (deadman = "twin"): send it repeatedly while the button is down.
    [TwinSchema("DeadmanCommand")]
    public sealed class DeadmanCommand : CommandMessage { public DeadmanCommand() : base("deadman") { } }

    /// Just the "type" of an incoming text frame, to pick the class to parse it as.
    public sealed class Envelope
    {
        [JsonProperty("type")] public string Type;
    }
}
